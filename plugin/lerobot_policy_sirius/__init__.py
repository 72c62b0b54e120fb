"""Found by LeRobot's third-party plugin discovery; importing lerobot_sirius registers its types."""

import lerobot_sirius  # noqa: F401
