"""robosuite, imported with stop signals held back until the import is complete.

Importing robosuite imports MuJoCo's viewer and with it the glfw package, which starts a child
Python to read its library's version. A SIGTERM raised in the middle of that import would leave the
child running after the run has stopped, so every module of ours that needs robosuite imports it
from here (see ``stopping.signals_deferred``). Import this module lazily: robosuite takes seconds.
"""

from lerobot_sirius.stopping import signals_deferred

with signals_deferred():
    import robosuite
    import robosuite.utils.transform_utils as transform_utils
    from robosuite.controllers import load_composite_controller_config

__all__ = ["load_composite_controller_config", "robosuite", "transform_utils"]
