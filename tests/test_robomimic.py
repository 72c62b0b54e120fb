"""robomimic's HDF5 layout in and out, and robomimic's own BC-RNN as a peer (the ``robomimic`` extra)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

h5py = pytest.importorskip("h5py")
pytest.importorskip("robomimic")

from lerobot_sirius.cli import main  # noqa: E402
from lerobot_sirius.data.labels import DataClass  # noqa: E402
from lerobot_sirius.data.round_dataset import load_info, read_columns, read_labels  # noqa: E402
from lerobot_sirius.envs.robosuite_env import STATE_KEYS, RobosuiteEnv  # noqa: E402
from lerobot_sirius.experts import make_expert  # noqa: E402
from lerobot_sirius.testing.datasets import Episode, camera_feature, low_dim_features, write_dataset  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
D, R, I, P = DataClass.DEMO, DataClass.ROBOT, DataClass.INTV, DataClass.PREINTV
LIFT_FRAMES = 60
# The Sirius authors' codes: demo -1, robot 0, intervention 1.
AUTHOR_DEMO, AUTHOR_ROBOT, AUTHOR_INTV = -1, 0, 1


def scripted_episode(env: RobosuiteEnv, seed: int) -> dict[str, np.ndarray]:
    """``LIFT_FRAMES`` steps of the scripted Lift expert, as robomimic's per-demo arrays."""
    expert = make_expert("Lift")
    env.reset(seed=seed)
    expert.reset(seed)
    rows: dict[str, list] = {k: [] for k in (*STATE_KEYS, "object", "actions", "rewards", "dones", "states")}
    for t in range(LIFT_FRAMES):
        raw = env.raw_obs
        for key in STATE_KEYS:
            rows[key].append(raw[key])
        rows["object"].append(raw["object-state"])
        rows["states"].append(env.sim_env.sim.get_state().flatten())
        action = expert.act(env)
        _, reward, _, _, _ = env.step(action)
        rows["actions"].append(action)
        rows["rewards"].append(reward)
        rows["dones"].append(t == LIFT_FRAMES - 1)
    return {k: np.asarray(v) for k, v in rows.items()}


def write_robomimic_file(path: Path, episodes: list[dict[str, np.ndarray]], labels: list[np.ndarray]) -> Path:
    """A file in robomimic's documented layout, with the Sirius authors' ``action_modes`` and ``round``."""
    with h5py.File(path, "w") as f:
        data = f.create_group("data")
        for i, (episode, modes) in enumerate(zip(episodes, labels, strict=True)):
            demo = data.create_group(f"demo_{i}")
            for key in (*STATE_KEYS, "object"):
                demo.create_dataset(f"obs/{key}", data=episode[key])
                demo.create_dataset(f"next_obs/{key}", data=np.r_[episode[key][1:], episode[key][-1:]])
            for key in ("actions", "rewards", "dones", "states"):
                demo.create_dataset(key, data=episode[key])
            demo.create_dataset("action_modes", data=modes)
            demo.create_dataset("round", data=np.full(len(modes), 0 if (modes == AUTHOR_DEMO).all() else 1))
            demo.attrs["num_samples"] = len(modes)
        data.attrs["total"] = sum(len(m) for m in labels)
        data.attrs["env_args"] = json.dumps(
            {"env_name": "Lift", "type": 1, "env_kwargs": {"control_freq": 20}}
        )
        f.create_dataset("mask/train", data=np.array([f"demo_{i}" for i in range(len(episodes))], dtype="S"))
    return path


@pytest.fixture(scope="module")
def lift_file(tmp_path_factory) -> Path:
    """Two scripted Lift episodes: a demonstration, and a deployment with a 20-frame intervention."""
    env = RobosuiteEnv(task="Lift")
    try:
        episodes = [scripted_episode(env, seed) for seed in (0, 1)]
    finally:
        env.close()
    deployment = np.full(LIFT_FRAMES, AUTHOR_ROBOT)
    deployment[20:40] = AUTHOR_INTV
    labels = [np.full(LIFT_FRAMES, AUTHOR_DEMO), deployment]
    return write_robomimic_file(tmp_path_factory.mktemp("robomimic") / "lift.hdf5", episodes, labels)


def test_a_robomimic_file_imports_trains_exports_and_trains_in_robomimic(lift_file, tmp_path, capsys):
    rounds = tmp_path / "rounds"
    assert main(["import", "--from=robomimic", f"--input={lift_file}", f"--output.root={rounds}"]) == 0
    assert "2 episodes, 120 frames, 20 INTV, round 0, 1" in capsys.readouterr().out
    labels = read_labels(rounds)
    deployment = [R] * 5 + [P] * 15 + [I] * 20 + [R] * 20  # PREINTV derived, 15 frames by default
    assert labels.data_class.tolist() == [D] * LIFT_FRAMES + deployment
    assert labels.round.tolist() == [0] * LIFT_FRAMES + [1] * LIFT_FRAMES
    features = load_info(rounds)["features"]
    assert features["observation.state"]["shape"] == [9] and features["observation.environment_state"][
        "shape"
    ] == [10]
    cols = read_columns(rounds, ["observation.state", "observation.environment_state", "action"])
    with h5py.File(lift_file, "r") as f:
        demo = f["data/demo_1"]
        state = np.concatenate([demo[f"obs/{k}"][()] for k in STATE_KEYS], axis=1)
        np.testing.assert_array_equal(cols["observation.state"][LIFT_FRAMES:], state.astype(np.float32))
        np.testing.assert_array_equal(
            cols["observation.environment_state"][:LIFT_FRAMES],
            f["data/demo_0/obs/object"][()].astype(np.float32),
        )
        np.testing.assert_array_equal(cols["action"][LIFT_FRAMES:], demo["actions"][()].astype(np.float32))

    policy = tmp_path / "policy"
    assert (
        main(
            [
                "train",
                f"--dataset.root={rounds}",
                "--policy.type=bc_rnn",
                "--policy.push_to_hub=false",
                "--policy.device=cpu",
                "--steps=3",
                "--batch_size=4",
                "--save_freq=3",
                "--log_freq=1",
                f"--output_dir={policy}",
            ]
        )
        == 0
    )
    assert (policy / "checkpoints" / "last" / "pretrained_model" / "model.safetensors").is_file()

    exported = tmp_path / "exported.hdf5"
    assert main(["export", "--to=robomimic", f"--dataset.root={rounds}", f"--output={exported}"]) == 0
    assert "2 demos, 120 frames" in capsys.readouterr().out
    import robomimic.utils.obs_utils as obs_utils
    from robomimic.utils.dataset import SequenceDataset

    obs_utils.initialize_obs_utils_with_obs_specs({"obs": {"low_dim": [*STATE_KEYS, "object"], "rgb": []}})
    dataset = SequenceDataset(
        hdf5_path=str(exported),
        obs_keys=[*STATE_KEYS, "object"],
        dataset_keys=["actions", "intv_labels"],
        seq_length=10,
        hdf5_cache_mode="all",
    )
    assert len(dataset) == 2 * LIFT_FRAMES
    window = dataset[LIFT_FRAMES + 5]  # demo_1, frame 5: PREINTV (the authors' -10) up to the intervention
    assert window["intv_labels"].tolist() == [-10] * 10 and window["obs"]["object"].shape == (10, 10)

    from lerobot_sirius.robomimic_peer import RobomimicBCRNNSettings, train_robomimic

    settings = RobomimicBCRNNSettings(steps=4, save_every_steps=2, batch_size=8)
    saved = train_robomimic(exported, tmp_path / "robomimic", "lift", settings, tmp_path / "robomimic.log")
    assert sorted(saved) == [2, 4] and all(p.is_file() for p in saved.values())
    capsys.readouterr()
    assert (
        main(
            [
                "eval",
                "--policy.type=robomimic",
                f"--policy.path={saved[4]}",
                "--env.task=Lift",
                "--env.episode_length=5",
                "--eval.n_episodes=2",
                "--json",
            ]
        )
        == 0
    )
    result = json.loads(capsys.readouterr().out)
    assert [e["length"] for e in result["episodes"]] == [5, 5] and [
        e["seed"] for e in result["episodes"]
    ] == [0, 1]


def test_export_then_import_gives_back_the_dataset(tmp_path, capsys):
    features = {**low_dim_features(), "observation.images.front": camera_feature(8, dtype="image")}
    episodes = [
        Episode([D] * 12, round=0, success=True),
        Episode([R] * 10 + [I] * 6 + [R] * 4, round=1, success=True),
        Episode([I] * 3 + [R] * 9 + [I] * 2, round=2, success=False),
    ]
    source = write_dataset(tmp_path / "source", episodes, features=features, preintv_frames=4)
    exported = tmp_path / "d.hdf5"
    assert main(["export", "--to=robomimic", f"--dataset.root={source}", f"--output={exported}"]) == 0
    back = tmp_path / "back"
    assert (
        main(
            [
                "import",
                "--from=robomimic",
                f"--input={exported}",
                f"--output.root={back}",
                "--preintv_frames=4",
            ]
        )
        == 0
    )
    names = [
        "episode_index",
        "frame_index",
        "timestamp",
        "observation.state",
        "action",
        "class",
        "round",
        "next.success",
        "observation.images.front",
    ]
    before, after = read_columns(source, names), read_columns(back, names)
    for name in names:
        assert np.array_equal(np.asarray(before[name]), np.asarray(after[name])), name
    assert load_info(source)["features"] == load_info(back)["features"]
    assert read_labels(back).data_class.tolist()[12:32] == [R] * 6 + [P] * 4 + [I] * 6 + [R] * 4
    with h5py.File(exported, "r") as f:
        assert f["data/demo_1/action_modes"][()].tolist() == [0] * 10 + [1] * 6 + [0] * 4
        assert sorted(f["mask"]) == ["round_0", "round_1", "round_2"]
    assert main(["export", "--to=robomimic", f"--dataset.root={source}", f"--output={exported}"]) == 1
    assert "already exists" in capsys.readouterr().err


def test_a_foreign_file_gets_the_default_layout_and_obs_keys_pick(tmp_path, capsys):
    path = tmp_path / "foreign.hdf5"
    rng = np.random.default_rng(0)
    with h5py.File(path, "w") as f:
        for i in range(2):
            demo = f.create_group(f"data/demo_{i}")
            for key, width in (
                ("robot0_eef_pos", 3),
                ("robot0_eef_quat", 4),
                ("robot0_gripper_qpos", 2),
                ("robot0_joint_pos", 7),
                ("object", 14),
            ):
                demo.create_dataset(f"obs/{key}", data=rng.standard_normal((5, width)))
            demo.create_dataset(
                "obs/agentview_image", data=rng.integers(0, 255, (5, 8, 8, 3), dtype=np.uint8)
            )
            demo.create_dataset("actions", data=rng.uniform(-1, 1, (5, 7)))
            demo.attrs["num_samples"] = 5
        f["data"].attrs["env_args"] = json.dumps(
            {"env_name": "NutAssemblySquare", "type": 1, "env_kwargs": {}}
        )
    everything = tmp_path / "all"
    assert (
        main(
            ["import", "--from=robomimic", f"--input={path}", f"--output.root={everything}", "--video=false"]
        )
        == 0
    )
    assert "2 episodes, 10 frames, all DEMO, round 0" in capsys.readouterr().out
    features = load_info(everything)["features"]
    assert features["observation.state"]["names"][9:] == [f"robot0_joint_pos_{i}" for i in range(7)]
    assert features["observation.images.agentview"]["dtype"] == "image"
    picked = tmp_path / "picked"
    assert (
        main(
            [
                "import",
                "--from=robomimic",
                f"--input={path}",
                f"--output.root={picked}",
                "--obs_keys=[robot0_eef_pos,robot0_eef_quat,robot0_gripper_qpos,object]",
            ]
        )
        == 0
    )
    features = load_info(picked)["features"]
    assert features["observation.state"]["shape"] == [9] and features["observation.environment_state"][
        "shape"
    ] == [14]
    assert not any(name.startswith("observation.images") for name in features)


def bad_files(root: Path) -> dict[str, Path]:
    """One broken file per check of the import."""
    files = {name: root / f"{name}.hdf5" for name in ("text", "no_data", "no_actions", "keys", "codes")}
    files["text"].write_text("not hdf5\n")
    with h5py.File(files["no_data"], "w") as f:
        f.create_group("something_else")
    with h5py.File(files["no_actions"], "w") as f:
        f.create_dataset("data/demo_0/obs/object", data=np.zeros((3, 2)))
    with h5py.File(files["keys"], "w") as f:
        for i, key in enumerate(("object", "robot0_eef_pos")):
            f.create_dataset(f"data/demo_{i}/obs/{key}", data=np.zeros((3, 2)))
            f.create_dataset(f"data/demo_{i}/actions", data=np.zeros((3, 7)))
    with h5py.File(files["codes"], "w") as f:
        f.create_dataset("data/demo_0/obs/object", data=np.zeros((3, 2)))
        f.create_dataset("data/demo_0/actions", data=np.zeros((3, 7)))
        f.create_dataset("data/demo_0/action_modes", data=np.array([0, 1, 7]))
        f.create_dataset("data/demo_0/round", data=np.ones(3))
    return files


@pytest.mark.parametrize(
    ("name", "message"),
    [
        ("text", "not an HDF5 file"),
        ("no_data", "no 'data' group"),
        ("no_actions", "data/demo_0 has no 'actions'"),
        ("keys", "observation keys of data/demo_1 differ from data/demo_0's: ['object', 'robot0_eef_pos']"),
        ("codes", "data/demo_0/action_modes: unknown reference class codes [7]"),
    ],
)
def test_bad_robomimic_input_is_one_line(tmp_path, capsys, name, message):
    path = bad_files(tmp_path)[name]
    assert main(["import", "--from=robomimic", f"--input={path}", f"--output.root={tmp_path / 'out'}"]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(path) in err and message in err
    assert not (tmp_path / "out").exists()


def test_the_peer_benchmark_runs_end_to_end_on_tiny_settings(tmp_path):
    """The benchmark's whole path: demos, export, three trainings, paired evaluation, table and JSON."""
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "osmesa"), "HF_HUB_OFFLINE": "1"}
    demos = tmp_path / "demos"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "lerobot_sirius",
            "record",
            "--env.type=robosuite",
            "--env.task=NutAssemblySquare",
            "--teleop.type=simulated",
            f"--dataset.root={demos}",
            "--dataset.num_episodes=2",
            "--dataset.video=false",
            "--dataset.round=0",
        ],
        env=env,
        check=True,
        capture_output=True,
    )
    report = tmp_path / "peer.json"
    run = subprocess.run(
        [
            sys.executable,
            str(REPO / "scripts" / "bench_peer_robomimic.py"),
            "--out",
            str(tmp_path / "out"),
            "--demos",
            str(demos),
            "--budgets",
            "3200",
            "6400",
            "--seeds",
            "0",
            "--trials",
            "2",
            "--horizon",
            "5",
            "--workers",
            "1",
            "--json",
            str(report),
        ],
        env=env,
        capture_output=True,
        text=True,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    summary = json.loads(report.read_text())["summary"]
    assert summary["seeds_complete"] == [0]
    row = summary["budgets"]["6400"]
    assert row["ours"]["per_seed"] == [0.0] and row["ours_minus_robomimic_default"]["n"] == 2
    assert "ours - rm default" in run.stdout
