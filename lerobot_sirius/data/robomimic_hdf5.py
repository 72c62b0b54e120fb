"""Round datasets in and out of robomimic's HDF5 layout (docs/architecture.md, "robomimic HDF5").

robomimic keeps a dataset in one HDF5 file: ``data/demo_<i>/{obs/<key>, next_obs/<key>, actions,
rewards, dones, states}`` per episode, ``num_samples`` on each demo, ``total`` and ``env_args`` (JSON)
on ``data``, and optional filter keys ``mask/<name>`` listing demo names. The Sirius authors' code adds
per-frame labels next to the actions: ``action_modes`` (who acted: demo -1, robot 0, intervention 1),
``intv_labels`` (the same with pre-intervention -10) and ``round``.

Observation keys map to LeRobot features by a layout, a list of ``(obs key, width)`` per feature:
robosuite's proprioception keys (``robot0_eef_pos``, ``robot0_eef_quat``, ``robot0_gripper_qpos``) make
``observation.state``, ``object`` makes ``observation.environment_state``, an image key
``<camera>_image`` makes ``observation.images.<camera>``. An export writes its layout and the LeRobot
features into the ``lerobot_sirius`` attribute of ``data``, so that importing the file back restores
the dataset exactly; a file without it gets the layout from its keys (:func:`default_layout`).
Classes come from ``action_modes`` (or ``intv_labels``) when the file has them, else every frame is a
demonstration; PREINTV is derived when the episode is saved, as at recording time.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata
from lerobot.utils.utils import SuppressProgressBars
from tqdm import tqdm

from lerobot_sirius.action_space import ACTION_NAMES
from lerobot_sirius.compat import DEFAULT_FEATURES
from lerobot_sirius.data.keys import CLASS_FEATURE, ROUND_FEATURE, SUCCESS_FEATURE
from lerobot_sirius.data.labels import REFERENCE_CODES, DataClass, from_reference_codes
from lerobot_sirius.data.round_dataset import (
    DEFAULT_PREINTV_FRAMES,
    create_round_dataset,
    label_frame,
    load_info,
    read_columns,
    save_episode,
)
from lerobot_sirius.envs.robosuite_env import STATE_KEYS, STATE_NAMES, TASK_DESCRIPTIONS
from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.references import local_repo_id

ACTION_MODES_KEY = "action_modes"
INTV_LABELS_KEY = "intv_labels"
ROUND_KEY = "round"
LAYOUT_ATTR = "lerobot_sirius"
# A demo's task description, written by the export.
TASK_ATTR = "lerobot_task"
# Per-frame features with no robomimic counterpart travel in this group of each demo.
EXTRAS_GROUP = "lerobot"
IMAGE_SUFFIX = "_image"
OBJECT_KEY = "object"
STATE_FEATURE = "observation.state"
ENV_STATE_FEATURE = "observation.environment_state"
IMAGES_PREFIX = "observation.images."
CAMERA_DTYPES = ("video", "image")
# robosuite's proprioception widths, in the order of ``STATE_NAMES``.
STATE_WIDTHS: tuple[int, ...] = (3, 4, 2)
# robomimic's environment types (robomimic.envs.env_base.EnvType): robosuite, gym.
ROBOSUITE_ENV_TYPE, GYM_ENV_TYPE = 1, 2
DEFAULT_FPS = 20
# Columns the export reads from LeRobot and writes under robomimic's own names.
OUTCOME_COLUMNS = {"next.reward": "rewards", "next.done": "dones"}
# Our class codes as the Sirius authors' ``intv_labels`` (all four) and ``action_modes`` (who acted).
TO_REFERENCE: dict[int, int] = {int(ours): ref for ref, ours in REFERENCE_CODES.items()}
WHO_ACTED = {**TO_REFERENCE, int(DataClass.PREINTV): TO_REFERENCE[int(DataClass.ROBOT)]}

Layout = dict[str, list[tuple[str, int]]]


def h5py_module():
    """h5py (the ``robomimic`` extra), or a one-line error naming the extra."""
    try:
        import h5py
    except ImportError as err:
        raise SiriusDataError("robomimic files need h5py: pip install 'lerobot-sirius[robomimic]'") from err
    return h5py


@dataclass
class ExportSummary:
    output: Path
    episodes: int
    frames: int
    obs_keys: list[str]


def obs_layout(features: dict[str, dict]) -> Layout:
    """The robomimic observation keys of each observation feature of a LeRobot dataset."""
    robosuite = tuple(features.get(STATE_FEATURE, {}).get("names") or ()) == STATE_NAMES
    layout: Layout = {}
    for name, ft in features.items():
        if not name.startswith("observation."):
            continue
        if ft["dtype"] in CAMERA_DTYPES:
            layout[name] = [(name.removeprefix(IMAGES_PREFIX) + IMAGE_SUFFIX, 0)]
        elif robosuite and name == STATE_FEATURE:
            layout[name] = list(zip(STATE_KEYS, STATE_WIDTHS, strict=True))
        elif robosuite and name == ENV_STATE_FEATURE:
            layout[name] = [(OBJECT_KEY, int(np.prod(ft["shape"])))]
        else:
            layout[name] = [(name.removeprefix("observation."), int(np.prod(ft["shape"])))]
    return layout


def split_observation(observation: dict[str, np.ndarray], layout: Layout) -> dict[str, np.ndarray]:
    """robomimic's observation dict from LeRobot's (one frame, or frames along the first axis)."""
    out: dict[str, np.ndarray] = {}
    for feature, parts in layout.items():
        value = np.asarray(observation[feature])
        start = 0
        for key, width in parts:
            if width == 0:
                out[key] = value
                continue
            out[key] = value[..., start : start + width]
            start += width
    return out


def robomimic_env_args(task: str, fps: int) -> dict:
    """``env_args`` of the export: the robosuite task when the dataset is one of ours, else its task."""
    names = {description: env for env, description in TASK_DESCRIPTIONS.items()}
    if task in names:
        return {"env_name": names[task], "type": ROBOSUITE_ENV_TYPE, "env_kwargs": {"control_freq": fps}}
    return {"env_name": task, "type": GYM_ENV_TYPE, "env_kwargs": {}}


def _extras(features: dict[str, dict]) -> list[str]:
    """Per-frame features that robomimic has no name for (``next.success``, ``help_request`` ...)."""
    skip = {*DEFAULT_FEATURES, CLASS_FEATURE, ROUND_FEATURE, "action", *OUTCOME_COLUMNS}
    return [
        n
        for n, ft in features.items()
        if n not in skip and not n.startswith("observation.") and ft["dtype"] != "string"
    ]


def _camera_columns(root: Path, repo_id: str, keys: list[str]) -> dict[str, np.ndarray]:
    """Every frame of each camera as uint8 (frames, H, W, 3), decoded by LeRobotDataset."""
    if not keys:
        return {}
    dataset = LeRobotDataset(repo_id, root=root)
    frames = {key: [] for key in keys}
    for i in range(len(dataset)):
        item = dataset[i]
        for key in keys:
            chw = item[key].numpy()
            frames[key].append(np.round(np.moveaxis(chw, 0, -1) * 255).astype(np.uint8))
    return {key: np.stack(values) for key, values in frames.items()}


def export_robomimic(root: Path, output: Path, repo_id: str | None = None) -> ExportSummary:
    """Write the round dataset at ``root`` to ``output`` in robomimic's layout, labels included."""
    h5py = h5py_module()
    if output.exists():
        raise SiriusDataError(f"--output={output} already exists; choose another file")
    info = load_info(root)
    features = {n: ft for n, ft in info["features"].items() if n not in DEFAULT_FEATURES}
    if CLASS_FEATURE not in features:
        raise SiriusDataError(f"{root}: not a Sirius round dataset (no '{CLASS_FEATURE}'); import it first")
    layout = obs_layout(features)
    cameras = [n for n in layout if features[n]["dtype"] in CAMERA_DTYPES]
    extras = _extras(features)
    low_dim = [n for n in layout if n not in cameras]
    present = [c for c in OUTCOME_COLUMNS if c in features]
    labels = [CLASS_FEATURE, ROUND_FEATURE] if ROUND_FEATURE in features else [CLASS_FEATURE]
    cols = read_columns(root, ["episode_index", "task_index", "action", *labels, *low_dim, *present, *extras])
    cols.setdefault(ROUND_FEATURE, np.zeros(len(cols["index"]), dtype=np.int64))
    repo_id = repo_id or local_repo_id(root)
    cols.update(_camera_columns(root, repo_id, cameras))
    tasks = _task_names(root, repo_id)
    episodes = np.asarray(cols["episode_index"])
    first_task = tasks[int(np.asarray(cols["task_index"])[0])]
    attrs = {"features": features, "layout": layout, "fps": info["fps"], "robot_type": info.get("robot_type")}
    output.parent.mkdir(parents=True, exist_ok=True)
    partial = output.with_name(output.name + ".partial")
    obs_keys: list[str] = [key for parts in layout.values() for key, _ in parts]
    try:
        with h5py.File(partial, "w") as f:
            data = f.create_group("data")
            rounds: dict[int, list[str]] = {}
            for i, episode in enumerate(np.unique(episodes)):
                rows = np.flatnonzero(episodes == episode)
                name = f"demo_{i}"
                demo = data.create_group(name)
                _write_demo(demo, cols, rows, layout, present, extras)
                demo.attrs[TASK_ATTR] = tasks[int(np.asarray(cols["task_index"])[rows[0]])]
                rounds.setdefault(int(np.asarray(cols[ROUND_FEATURE]).reshape(-1)[rows[0]]), []).append(name)
            data.attrs["total"] = int(episodes.size)
            data.attrs["env_args"] = json.dumps(robomimic_env_args(first_task, info["fps"]))
            data.attrs[LAYOUT_ATTR] = json.dumps(attrs)
            for round_index, names in sorted(rounds.items()):
                f.create_dataset(f"mask/round_{round_index}", data=np.array(names, dtype="S"))
    except BaseException:
        partial.unlink(missing_ok=True)
        raise
    partial.rename(output)
    return ExportSummary(output, len(np.unique(episodes)), int(episodes.size), obs_keys)


def _task_names(root: Path, repo_id: str) -> dict[int, str]:
    tasks = LeRobotDatasetMetadata(repo_id, root=root).tasks
    return {int(index): str(task) for task, index in zip(tasks.index, tasks["task_index"], strict=True)}


def _write_demo(
    demo, cols: dict, rows: np.ndarray, layout: Layout, present: list[str], extras: list[str]
) -> None:
    """One episode's datasets: obs, next_obs (the next frame's, the last repeated), actions, labels."""
    observation = {feature: np.asarray(cols[feature])[rows] for feature in layout}
    following = np.minimum(np.arange(rows.size) + 1, rows.size - 1)
    for key, value in split_observation(observation, layout).items():
        demo.create_dataset(f"obs/{key}", data=value)
        demo.create_dataset(f"next_obs/{key}", data=value[following])
    demo.create_dataset("actions", data=np.asarray(cols["action"])[rows])
    for column in present:
        demo.create_dataset(OUTCOME_COLUMNS[column], data=np.asarray(cols[column]).reshape(-1)[rows])
    classes = np.asarray(cols[CLASS_FEATURE]).reshape(-1)[rows]
    demo.create_dataset(INTV_LABELS_KEY, data=np.vectorize(TO_REFERENCE.get)(classes).astype(np.int64))
    demo.create_dataset(ACTION_MODES_KEY, data=np.vectorize(WHO_ACTED.get)(classes).astype(np.int64))
    demo.create_dataset(ROUND_KEY, data=np.asarray(cols[ROUND_FEATURE]).reshape(-1)[rows].astype(np.int64))
    for name in extras:
        demo.create_dataset(f"{EXTRAS_GROUP}/{name}", data=np.asarray(cols[name])[rows])
    demo.attrs["num_samples"] = int(rows.size)


@dataclass
class RobomimicFile:
    """What an import reads from a file: its demos (in order), layout, features and env metadata."""

    path: Path
    demos: list[str]
    layout: Layout
    features: dict[str, dict]
    fps: int
    env_args: dict
    labelled: bool


def _fail(path: Path, message: str) -> SiriusDataError:
    return SiriusDataError(f"{path}: {message}")


def _demo_number(name: str) -> int:
    return int(name.rsplit("_", 1)[1]) if name.rsplit("_", 1)[-1].isdigit() else -1


def read_demo_list(f, path: Path, filter_key: str | None) -> list[str]:
    """The demos to import, in robomimic's order (by number), checked for ``actions``."""
    if "data" not in f:
        raise _fail(path, "no 'data' group, so not a robomimic dataset")
    if filter_key is not None:
        if f"mask/{filter_key}" not in f:
            masks = sorted(f["mask"]) if "mask" in f else []
            raise _fail(path, f"--filter_key={filter_key}: no mask/{filter_key} (masks: {masks})")
        demos = [n.decode() if isinstance(n, bytes) else str(n) for n in f[f"mask/{filter_key}"][()]]
    else:
        demos = list(f["data"].keys())
    demos = sorted(demos, key=_demo_number)
    if not demos:
        raise _fail(path, "no demos under 'data'")
    for name in demos:
        if name not in f["data"]:
            raise _fail(path, f"mask/{filter_key} names data/{name}, which does not exist")
        if "actions" not in f["data"][name]:
            raise _fail(path, f"data/{name} has no 'actions'")
    return demos


def check_obs_keys(f, path: Path, demos: list[str]) -> dict[str, tuple[int, ...]]:
    """Every demo's observation keys and per-frame shapes, which must match the first demo's."""
    first = f["data"][demos[0]]
    if "obs" not in first:
        raise _fail(path, f"data/{demos[0]} has no 'obs' group")
    shapes = {key: first["obs"][key].shape[1:] for key in first["obs"]}
    for name in demos[1:]:
        group = f["data"][name]
        keys = set(group["obs"]) if "obs" in group else set()
        if keys != set(shapes):
            diff = sorted(keys ^ set(shapes))
            raise _fail(path, f"observation keys of data/{name} differ from data/{demos[0]}'s: {diff}")
        for key in keys:
            if group["obs"][key].shape[1:] != shapes[key]:
                raise _fail(
                    path,
                    f"data/{name}/obs/{key} has shape {group['obs'][key].shape[1:]}, "
                    f"data/{demos[0]}'s has {shapes[key]}",
                )
    return shapes


def is_image_key(key: str, shape: tuple[int, ...]) -> bool:
    return key.endswith(IMAGE_SUFFIX) and len(shape) == 3


def default_layout(shapes: dict[str, tuple[int, ...]], obs_keys: list[str] | None, path: Path) -> Layout:
    """The layout of a file without ours: robosuite's proprioception keys (``robot*``) in
    ``observation.state``, other low-dim keys in ``observation.environment_state``, images each a
    camera; ``obs_keys`` picks and orders the low-dim keys (default: all, proprioception first)."""
    unknown = sorted(set(obs_keys or ()) - set(shapes))
    if unknown:
        raise _fail(path, f"--obs_keys: {unknown} not among the file's observation keys {sorted(shapes)}")
    images = [k for k in shapes if is_image_key(k, shapes[k])]
    low_dim = [k for k in shapes if k not in images and len(shapes[k]) <= 1]
    if obs_keys is not None:
        low_dim = [k for k in obs_keys if k in low_dim]
        images = [k for k in images if k in obs_keys]
    canonical = [k for k in STATE_KEYS if k in low_dim]
    robot = canonical + sorted(k for k in low_dim if k.startswith("robot") and k not in canonical)
    other = [k for k in low_dim if k not in robot]
    if obs_keys is None:
        other = sorted(other)
    layout: Layout = {}
    if robot:
        layout[STATE_FEATURE] = [(k, int(np.prod(shapes[k]))) for k in robot]
    if other:
        layout[ENV_STATE_FEATURE] = [(k, int(np.prod(shapes[k]))) for k in other]
    for key in images:
        layout[IMAGES_PREFIX + key.removesuffix(IMAGE_SUFFIX)] = [(key, 0)]
    if not layout:
        raise _fail(path, f"no low-dim or image observation keys to import among {sorted(shapes)}")
    return layout


def default_features(
    layout: Layout, shapes: dict[str, tuple[int, ...]], action_dim: int, video: bool
) -> dict[str, dict]:
    """LeRobot features of a default layout: float32 states named after their keys, RGB cameras."""
    features: dict[str, dict] = {}
    for name, parts in layout.items():
        if parts[0][1] == 0:
            shape = tuple(int(s) for s in shapes[parts[0][0]])
            features[name] = {
                "dtype": "video" if video else "image",
                "shape": shape,
                "names": ["height", "width", "channels"],
            }
            continue
        keys = [key for key, _ in parts]
        if name == STATE_FEATURE and tuple(keys) == STATE_KEYS:
            names = list(STATE_NAMES)
        else:
            names = [f"{key}_{i}" for key, width in parts for i in range(width)]
        features[name] = {"dtype": "float32", "shape": (len(names),), "names": names}
    action_names = list(ACTION_NAMES) if action_dim == len(ACTION_NAMES) else None
    features["action"] = {"dtype": "float32", "shape": (action_dim,), "names": action_names}
    features["next.reward"] = {"dtype": "float32", "shape": (1,), "names": None}
    features["next.done"] = {"dtype": "bool", "shape": (1,), "names": None}
    features[SUCCESS_FEATURE] = {"dtype": "bool", "shape": (1,), "names": None}
    return features


def open_robomimic(
    path: Path, filter_key: str | None, obs_keys: list[str] | None, video: bool
) -> RobomimicFile:
    """Check ``path`` and read what an import needs, with a one-line error for what is wrong."""
    h5py = h5py_module()
    if not path.is_file():
        raise SiriusDataError(f"--input={path}: no such file")
    if not h5py.is_hdf5(path):
        raise _fail(path, "not an HDF5 file")
    with h5py.File(path, "r") as f:
        demos = read_demo_list(f, path, filter_key)
        shapes = check_obs_keys(f, path, demos)
        first = f["data"][demos[0]]
        labelled = ACTION_MODES_KEY in first or INTV_LABELS_KEY in first
        env_args = json.loads(f["data"].attrs.get("env_args", "{}"))
        stored = f["data"].attrs.get(LAYOUT_ATTR)
        if stored is not None and obs_keys is None:
            ours = json.loads(stored)
            layout = {name: [(key, int(w)) for key, w in parts] for name, parts in ours["layout"].items()}
            features = {n: {**ft, "shape": tuple(ft["shape"])} for n, ft in ours["features"].items()}
            features = {n: ft for n, ft in features.items() if n not in (CLASS_FEATURE, ROUND_FEATURE)}
            fps = int(ours["fps"])
        else:
            layout = default_layout(shapes, obs_keys, path)
            features = default_features(layout, shapes, int(first["actions"].shape[1]), video)
            fps = int(env_args.get("env_kwargs", {}).get("control_freq", DEFAULT_FPS))
    return RobomimicFile(path, demos, layout, features, fps, env_args, labelled)


def demo_classes(demo, path: Path, name: str) -> np.ndarray:
    """A demo's classes from the authors' labels (PREINTV re-derived at save), else all DEMO."""
    length = int(demo["actions"].shape[0])
    key = (
        ACTION_MODES_KEY if ACTION_MODES_KEY in demo else INTV_LABELS_KEY if INTV_LABELS_KEY in demo else None
    )
    if key is None:
        return np.full(length, int(DataClass.DEMO), dtype=np.int64)
    codes = np.asarray(demo[key][()]).reshape(-1)
    if codes.size != length:
        raise _fail(path, f"data/{name}/{key} has {codes.size} frames, its actions {length}")
    try:
        return from_reference_codes(codes.astype(np.int64))
    except SiriusDataError as err:
        raise _fail(path, f"data/{name}/{key}: {err}") from err


def demo_round(demo, round_index: int | None, labelled: bool, path: Path, name: str) -> int:
    """The demo's round: ``--round``, else the file's ``round`` key, else 0 for demonstrations."""
    if round_index is not None:
        return round_index
    if ROUND_KEY in demo:
        values = np.unique(np.asarray(demo[ROUND_KEY][()]).reshape(-1))
        if values.size != 1:
            raise _fail(path, f"data/{name}/{ROUND_KEY} holds several rounds {values.tolist()}")
        return int(values[0])
    if labelled:
        raise _fail(path, "its demos carry intervention labels but no 'round'; give --round=N")
    return 0


def demo_frames(demo, source: RobomimicFile, task: str) -> list[dict]:
    """The LeRobot frames of one demo (without labels)."""
    length = int(demo["actions"].shape[0])
    obs = {key: np.asarray(demo["obs"][key][()]) for parts in source.layout.values() for key, _ in parts}
    columns: dict[str, np.ndarray] = {}
    for name, parts in source.layout.items():
        if parts[0][1] == 0:
            columns[name] = obs[parts[0][0]].astype(np.uint8)
        else:
            columns[name] = np.concatenate([obs[k].reshape(length, -1) for k, _ in parts], axis=1)
    columns["action"] = np.asarray(demo["actions"][()])
    rewards = np.asarray(demo["rewards"][()]).reshape(-1) if "rewards" in demo else np.zeros(length)
    dones = np.asarray(demo["dones"][()]).reshape(-1) if "dones" in demo else np.arange(length) == length - 1
    columns["next.reward"] = rewards.reshape(-1, 1)
    columns["next.done"] = dones.astype(bool).reshape(-1, 1)
    # robomimic has no success flag: robosuite's sparse reward is 1 on solved frames.
    columns[SUCCESS_FEATURE] = (rewards >= 1).reshape(-1, 1)
    if EXTRAS_GROUP in demo:
        for name in demo[EXTRAS_GROUP]:
            columns[name] = np.asarray(demo[EXTRAS_GROUP][name][()])
    frames = []
    for t in range(length):
        frame = {"task": task}
        for name, ft in source.features.items():
            value = columns[name][t]
            frame[name] = value if ft["dtype"] in CAMERA_DTYPES else np.asarray(value).reshape(ft["shape"])
            if ft["dtype"] not in CAMERA_DTYPES:
                frame[name] = frame[name].astype(ft["dtype"])
        frames.append(frame)
    return frames


def import_robomimic(
    path: Path,
    output: Path,
    output_repo_id: str | None = None,
    round_index: int | None = None,
    preintv_frames: int = DEFAULT_PREINTV_FRAMES,
    filter_key: str | None = None,
    obs_keys: list[str] | None = None,
    video: bool = True,
) -> Path:
    """Write the robomimic file at ``path`` to ``output`` as a round dataset; returns ``output``.

    The dataset is written beside ``output`` and moved there once complete, so an interrupted import
    leaves nothing at ``output``.
    """
    h5py = h5py_module()
    if output.exists():
        raise SiriusDataError(f"--output.root={output} already exists; choose another folder")
    source = open_robomimic(path, filter_key, obs_keys, video)
    if round_index is not None and round_index != 0 and not source.labelled:
        raise _fail(path, f"--round={round_index}: the file has no intervention labels; demos are round 0")
    default_task = TASK_DESCRIPTIONS.get(source.env_args.get("env_name", ""), source.env_args.get("env_name"))
    with h5py.File(path, "r") as f:
        labels = {name: (demo_classes(f["data"][name], path, name),
                         demo_round(f["data"][name], round_index, source.labelled, path, name))
                  for name in source.demos}  # fmt: skip
    partial = output.with_name(output.name + ".partial")
    shutil.rmtree(partial, ignore_errors=True)
    use_videos = any(ft["dtype"] == "video" for ft in source.features.values())
    dataset = create_round_dataset(
        output_repo_id or local_repo_id(output), partial, source.fps, source.features, use_videos=use_videos
    )
    try:
        with h5py.File(path, "r") as f, SuppressProgressBars():
            for name in tqdm(source.demos, desc="import", unit="demo", leave=False):
                demo = f["data"][name]
                task = str(demo.attrs.get(TASK_ATTR, default_task or "robomimic"))
                classes, r = labels[name]
                for frame, data_class in zip(demo_frames(demo, source, task), classes, strict=True):
                    dataset.add_frame(label_frame(frame, int(data_class), r))
                save_episode(dataset, preintv_frames)
        dataset.finalize()
    except BaseException:
        shutil.rmtree(partial, ignore_errors=True)
        raise
    partial.rename(output)
    return output
