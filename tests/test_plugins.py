"""``import lerobot_sirius`` alone registers every type with LeRobot, quietly and without heavy imports."""

import json
import subprocess
import sys

PROBE = """
import json, sys
import lerobot_sirius
from lerobot.configs.policies import PreTrainedConfig
from lerobot.envs.configs import EnvConfig
from lerobot.robots.config import RobotConfig
from lerobot_sirius.teleop.config import GatedTeleopConfig
print(json.dumps({
    "policy": PreTrainedConfig.get_choice_class("bc_rnn").__name__,
    "env": EnvConfig.get_choice_class("robosuite").__name__,
    "robot": RobotConfig.get_choice_class("robosuite_sim").__name__,
    "teleops": sorted(GatedTeleopConfig.get_known_choices()),
    "heavy": sorted(m for m in ("robosuite", "mujoco", "pynput", "hid", "pygame") if m in sys.modules),
}))
"""


def test_import_registers_everything_prints_nothing_and_loads_no_simulator_or_device():
    done = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stderr == ""
    found = json.loads(done.stdout)
    assert found["policy"] == "BCRNNConfig"
    assert found["env"] == "RobosuiteEnvConfig"
    assert found["robot"] == "RobosuiteRobotConfig"
    assert {"spacemouse", "keyboard", "gamepad", "simulated"} <= set(found["teleops"])
    assert found["heavy"] == []


def test_a_checkpoint_loads_through_lerobot_factories_after_the_import_alone(tmp_path):
    probe = f"""
import lerobot_sirius
from lerobot.configs.policies import PreTrainedConfig
from lerobot.policies.factory import get_policy_class
from lerobot_sirius.policies.bc_rnn.configuration_bc_rnn import BCRNNConfig
from lerobot.configs.types import FeatureType, PolicyFeature
cfg = BCRNNConfig(device="cpu", rnn_hidden_dim=8, rnn_num_layers=1, push_to_hub=False,
    input_features={{"observation.state": PolicyFeature(FeatureType.STATE, (3,))}},
    output_features={{"action": PolicyFeature(FeatureType.ACTION, (2,))}})
get_policy_class("bc_rnn")(cfg).save_pretrained(r"{tmp_path}")
"""
    saved = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    assert saved.returncode == 0, saved.stderr[-2000:]
    load = f"""
import lerobot_sirius
from lerobot.configs.policies import PreTrainedConfig
print(PreTrainedConfig.from_pretrained(r"{tmp_path}").rnn_hidden_dim)
"""
    loaded = subprocess.run([sys.executable, "-c", load], capture_output=True, text=True, timeout=120)
    assert loaded.returncode == 0, loaded.stderr[-2000:]
    assert loaded.stdout.strip() == "8"
