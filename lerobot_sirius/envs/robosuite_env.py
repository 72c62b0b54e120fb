"""A Gymnasium environment over robosuite manipulation tasks (Panda arm, OSC pose control).

The environment is a thin wrapper: robosuite does the simulation and control; this module only
fixes the action space (7-D OSC_POSE delta plus gripper, in [-1, 1]), maps robosuite's observations
to LeRobot's gym convention, makes seeded resets reproducible, and reports ``info["is_success"]``.

Raw observations follow LeRobot's gym convention, so that ``lerobot.envs.utils.preprocess_observation``
and ``lerobot-eval`` understand them: ``agent_pos`` (eef pos, eef quat, gripper qpos),
``environment_state`` (robosuite's ``object-state``) and, with cameras, ``pixels/<camera>``.
``lerobot_observation`` renames them to the dataset names of docs/architecture.md, "Data schema and classes"
(``observation.state``, ``observation.environment_state``, ``observation.images.<camera>``), and
``RobosuiteEnv.features`` gives the matching LeRobot dataset feature dict.

Every environment of a task is built from the same seeded model (``build_seed``), and ``reset(seed=s)``
seeds robosuite's placement sampling, so equal seeds give equal initial states across processes.

Privileged simulator state (object poses, used by scripted experts and the simulated operator) is
read through ``env.unwrapped.sim_env`` (the robosuite environment) and ``env.unwrapped.raw_obs``
(robosuite's last observation dict, e.g. ``cube_pos`` or ``SquareNut_quat``).
"""

from __future__ import annotations

import contextlib
import logging
import os
import random
from collections.abc import Iterator, Sequence
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from lerobot_sirius.action_space import ACTION_DIM, ACTION_NAMES
from lerobot_sirius.errors import SiriusDataError

os.environ.setdefault("MUJOCO_GL", "osmesa")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

STATE_NAMES: tuple[str, ...] = (
    "eef_pos_x",
    "eef_pos_y",
    "eef_pos_z",
    "eef_quat_x",
    "eef_quat_y",
    "eef_quat_z",
    "eef_quat_w",
    "gripper_qpos_left",
    "gripper_qpos_right",
)
CAMERAS: tuple[str, ...] = ("agentview", "robot0_eye_in_hand")
# Default horizon (control steps) and length of robosuite's ``object-state`` per supported task.
TASK_HORIZONS: dict[str, int] = {"Lift": 200, "NutAssemblySquare": 400, "ToolHang": 700}
ENV_STATE_DIMS: dict[str, int] = {"Lift": 10, "NutAssemblySquare": 14, "ToolHang": 44}
TASK_DESCRIPTIONS: dict[str, str] = {
    "Lift": "lift the cube",
    "NutAssemblySquare": "put the square nut on the square peg",
    "ToolHang": "hang the tool on the frame",
}
DEFAULT_CONTROL_FREQ = 20
DEFAULT_IMAGE_SIZE = 84

STATE_KEYS: tuple[str, ...] = ("robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos")


def check_task(task: str) -> str:
    """Return ``task`` if supported, else raise a one-line error naming the flag."""
    if task not in TASK_HORIZONS:
        raise SiriusDataError(f"--env.task={task!r} is not supported; choose one of {sorted(TASK_HORIZONS)}")
    return task


def check_cameras(cameras: Sequence[str]) -> tuple[str, ...]:
    """Return ``cameras`` as a tuple if all are known, else raise a one-line error naming the flag."""
    unknown = [c for c in cameras if c not in CAMERAS]
    if unknown:
        raise SiriusDataError(f"--env.cameras: unknown camera(s) {unknown}; choose from {list(CAMERAS)}")
    return tuple(cameras)


def dataset_features(task: str, cameras: Sequence[str] = (), image_size: int = DEFAULT_IMAGE_SIZE) -> dict:
    """LeRobot dataset features (dtype, shape, names) of the observations and the action."""
    n_env = ENV_STATE_DIMS[check_task(task)]
    features: dict[str, dict] = {
        "observation.state": {"dtype": "float32", "shape": (len(STATE_NAMES),), "names": list(STATE_NAMES)},
        "observation.environment_state": {
            "dtype": "float32",
            "shape": (n_env,),
            "names": [f"object_state_{i}" for i in range(n_env)],
        },
    }
    for cam in check_cameras(cameras):
        features[f"observation.images.{cam}"] = {
            "dtype": "video",
            "shape": (image_size, image_size, 3),
            "names": ["height", "width", "channels"],
        }
    features["action"] = {"dtype": "float32", "shape": (ACTION_DIM,), "names": list(ACTION_NAMES)}
    return features


def lerobot_observation(obs: dict[str, Any]) -> dict[str, np.ndarray]:
    """Rename a raw gym observation to LeRobot dataset names (``observation.state`` ...)."""
    out = {
        "observation.state": obs["agent_pos"],
        "observation.environment_state": obs["environment_state"],
    }
    for cam, image in obs.get("pixels", {}).items():
        out[f"observation.images.{cam}"] = image
    return out


@contextlib.contextmanager
def seeded_global_rngs(seed: int) -> Iterator[None]:
    """Seed Python's and NumPy's global RNGs for the block, then restore them.

    robosuite samples object placements and joint noise from the global RNGs, so a reproducible
    reset needs them seeded; restoring them afterwards keeps the seeding local to the reset.
    """
    py_state, np_state = random.getstate(), np.random.get_state()
    random.seed(seed)
    np.random.seed(seed)
    try:
        yield
    finally:
        random.setstate(py_state)
        np.random.set_state(np_state)


def make_robosuite_env(
    task: str, horizon: int, cameras: tuple[str, ...], image_size: int, control_freq: int, offscreen: bool
) -> Any:
    """Build the robosuite environment: Panda, default OSC_POSE arm controller, object observations."""
    from lerobot_sirius.envs.robosuite_lib import load_composite_controller_config, robosuite

    logging.getLogger("robosuite_logs").setLevel(logging.ERROR)
    return robosuite.make(
        task,
        robots="Panda",
        controller_configs=load_composite_controller_config(controller="BASIC", robot="Panda"),
        has_renderer=False,
        has_offscreen_renderer=offscreen or bool(cameras),
        use_camera_obs=bool(cameras),
        use_object_obs=True,
        camera_names=list(cameras) or "agentview",
        camera_heights=image_size,
        camera_widths=image_size,
        control_freq=control_freq,
        horizon=horizon,
        ignore_done=True,
        hard_reset=False,
        reward_shaping=False,
    )


class RobosuiteEnv(gym.Env):
    """Gymnasium view of one robosuite task; see the module docstring for observations and state."""

    metadata: ClassVar[dict] = {"render_modes": ["rgb_array"], "render_fps": DEFAULT_CONTROL_FREQ}

    def __init__(
        self,
        task: str = "Lift",
        horizon: int | None = None,
        cameras: Sequence[str] = (),
        image_size: int = DEFAULT_IMAGE_SIZE,
        seed: int | None = None,
        control_freq: int = DEFAULT_CONTROL_FREQ,
        render_mode: str | None = None,
        terminate_on_success: bool = True,
        build_seed: int = 0,
    ):
        self.task = check_task(task)
        self.task_description = TASK_DESCRIPTIONS[task]
        self.cameras = check_cameras(cameras)
        self.image_size = image_size
        self.horizon = horizon or TASK_HORIZONS[task]
        self._max_episode_steps = self.horizon  # read by lerobot-eval through ``env.call``
        self.control_freq = control_freq
        self.render_mode = render_mode
        self.terminate_on_success = terminate_on_success
        self.metadata = {**self.metadata, "render_fps": control_freq}
        # Building draws from the global RNGs too (Lift's cube size): seed it, so that every
        # environment of a task is the same model and equal seeds give equal episodes.
        with seeded_global_rngs(build_seed):
            self.sim_env = make_robosuite_env(
                task, self.horizon, self.cameras, image_size, control_freq, render_mode == "rgb_array"
            )
        self.raw_obs: dict[str, np.ndarray] = {}
        self.elapsed_steps = 0
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(ACTION_DIM,), dtype=np.float32)
        self.observation_space = self._observation_space()
        if seed is not None:
            self.np_random, _ = gym.utils.seeding.np_random(seed)

    @property
    def features(self) -> dict:
        """LeRobot dataset features of this environment's observations and action."""
        return dataset_features(self.task, self.cameras, self.image_size)

    def _observation_space(self) -> gym.spaces.Dict:
        low_dim = {
            "agent_pos": gym.spaces.Box(-np.inf, np.inf, shape=(len(STATE_NAMES),), dtype=np.float32),
            "environment_state": gym.spaces.Box(
                -np.inf, np.inf, shape=(ENV_STATE_DIMS[self.task],), dtype=np.float32
            ),
        }
        if self.cameras:
            shape = (self.image_size, self.image_size, 3)
            low_dim["pixels"] = gym.spaces.Dict(
                {cam: gym.spaces.Box(0, 255, shape=shape, dtype=np.uint8) for cam in self.cameras}
            )
        return gym.spaces.Dict(low_dim)

    def _observation(self) -> dict[str, Any]:
        raw = self.raw_obs
        obs: dict[str, Any] = {
            "agent_pos": np.concatenate([raw[k] for k in STATE_KEYS]).astype(np.float32),
            "environment_state": raw["object-state"].astype(np.float32),
        }
        if self.cameras:
            # robosuite renders with OpenGL's bottom-up rows; flip to the usual top-down image.
            obs["pixels"] = {cam: np.ascontiguousarray(raw[f"{cam}_image"][::-1]) for cam in self.cameras}
        return obs

    def is_success(self) -> bool:
        """Whether the task is solved in the current simulator state."""
        return bool(self.sim_env._check_success())

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        super().reset(seed=seed)
        with seeded_global_rngs(int(self.np_random.integers(2**31))):
            self.raw_obs = self.sim_env.reset()
        self.elapsed_steps = 0
        return self._observation(), {"is_success": False}

    def step(self, action: np.ndarray) -> tuple[dict, float, bool, bool, dict]:
        action = np.clip(np.asarray(action, dtype=np.float64).reshape(ACTION_DIM), -1.0, 1.0)
        self.raw_obs, reward, _, _ = self.sim_env.step(action)
        self.elapsed_steps += 1
        success = self.is_success()
        terminated = success and self.terminate_on_success
        truncated = self.elapsed_steps >= self.horizon
        return self._observation(), float(reward), terminated, truncated, {"is_success": success}

    def render(self) -> np.ndarray:
        """An ``agentview`` frame (needs ``render_mode="rgb_array"`` or cameras)."""
        if self.render_mode != "rgb_array" and not self.cameras:
            raise SiriusDataError("render() needs RobosuiteEnv(render_mode='rgb_array') or --env.cameras")
        size = self.image_size
        frame = self.sim_env.sim.render(camera_name="agentview", width=size, height=size)
        return np.ascontiguousarray(frame[::-1])

    def close(self) -> None:
        self.sim_env.close()
