"""lerobot-sirius: human-in-the-loop robot learning during deployment, on LeRobot.

Importing the package registers its policy, env, robot and teleoperator types with LeRobot's
factories (:func:`lerobot_sirius.plugins.register_all`).
"""

from lerobot_sirius.plugins import register_all

register_all()
