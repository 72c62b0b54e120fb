"""Policies of lerobot-sirius, registered with LeRobot's policy registry on import.

LeRobot's plugin loader (``--policy.discover_packages_path=lerobot_sirius``) imports every direct
submodule of the package, so importing the configurations here is what makes ``--policy.type=bc_rnn``
(and ``iql``) known to LeRobot's parser and factories.
"""

from lerobot_sirius.policies.bc_rnn.configuration_bc_rnn import BCRNNConfig
from lerobot_sirius.policies.iql.configuration_iql import IQLConfig

__all__ = ["BCRNNConfig", "IQLConfig"]
