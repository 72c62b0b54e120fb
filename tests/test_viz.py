"""``lerobot-sirius viz``: the .rrd it writes read back with rerun's dataframe API, and the static figure."""

from __future__ import annotations

import io

import numpy as np
import pyarrow.parquet as pq
import pytest
import rerun as rr
from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata
from matplotlib.backends.backend_agg import FigureCanvasAgg
from PIL import Image
from round_datasets import CAMERA, EPISODES, FPS, write_camera_rounds, write_image_episode
from rrd import entity_paths, indexed, static_row

from lerobot_sirius.cli import main as cli
from lerobot_sirius.data.labels import DataClass
from lerobot_sirius.data.round_dataset import read_episodes, read_labels
from lerobot_sirius.data.workload import workload_by_round
from lerobot_sirius.viz.blueprint import viz_blueprint
from lerobot_sirius.viz.figure import timeline_figure
from lerobot_sirius.viz.layout import TimelineLayout, timeline_extent
from lerobot_sirius.viz.metrics import WORKLOAD_METRICS, metric_entity, workload_series
from lerobot_sirius.viz.rollout import CLASS_ENTITY, INTERVENTION_ENTITY, rollout_entity, series_features
from lerobot_sirius.viz.timelines import round_entity


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    return write_camera_rounds(tmp_path_factory.mktemp("viz") / "rounds")


@pytest.fixture(scope="module")
def saved(root, tmp_path_factory):
    out = tmp_path_factory.mktemp("viz_out")
    rrd, png = out / "rounds.rrd", out / "timelines.png"
    assert cli(["viz", f"--dataset.root={root}", f"--save={rrd}", f"--png={png}"]) == 0
    return rrd, rrd, png


def classes_by_episode(root) -> dict[int, list[int]]:
    labels = read_labels(root)
    return {
        int(e): labels.data_class[labels.episode_index == e].tolist() for e in np.unique(labels.episode_index)
    }


def test_timelines_hold_every_frame_class_row_by_row(root, saved):
    recording, _, _ = saved
    expected = classes_by_episode(root)
    episodes = read_episodes(root)
    for r in np.unique(episodes.round):
        boxes = static_row(recording, f"/{round_entity(r)}")
        mins = np.array(boxes["Boxes2D:centers"]) - np.array(boxes["Boxes2D:half_sizes"])
        widths = np.rint(2 * np.array(boxes["Boxes2D:half_sizes"])[:, 0]).astype(int)
        ids = boxes["Boxes2D:class_ids"]
        rows: dict[float, list[int]] = {}
        for (x, y), w, c in sorted(
            zip(mins.tolist(), widths, ids, strict=True), key=lambda b: (b[0][1], b[0][0])
        ):
            assert x == len(rows.setdefault(round(y, 3), []))  # runs tile the row from frame 0, no gaps
            rows[round(y, 3)] += [c] * int(w)
        in_round = sorted(episodes.episode_index[episodes.round == r].tolist())
        assert list(rows.values()) == [expected[e] for e in in_round]
    (context,) = static_row(recording, "/timelines")["AnnotationContext:context"]
    info = {entry["class_id"]: entry["class_description"]["info"] for entry in context}
    assert {i: v["label"] for i, v in info.items()} == {int(c): c.name for c in DataClass}
    assert len({v["color"] for v in info.values()}) == len(DataClass)


def tensor_values(column) -> list:
    """The flat values of a tensor component as rerun's readers return it (one struct, or its buffer)."""
    value = (
        column[0] if isinstance(column, list) and len(column) == 1 and isinstance(column[0], dict) else column
    )
    buffer = value["buffer"] if isinstance(value, dict) else value
    return list(next(iter(buffer.values())) if isinstance(buffer, dict) else buffer)


def test_workload_bar_charts_match_workload_module(root, saved):
    recording, _, _ = saved
    by_round = workload_by_round(read_episodes(root))
    for name in WORKLOAD_METRICS:
        chart = static_row(recording, f"/{metric_entity(name)}")
        expected = {r: getattr(w, name) for r, w in by_round.items() if getattr(w, name) is not None}
        assert tensor_values(chart["BarChart:abscissa"]) == sorted(expected) == [1, 2]
        np.testing.assert_allclose(
            tensor_values(chart["BarChart:values"]), [expected[r] for r in sorted(expected)]
        )
    ratio = by_round[2].intervention_ratio
    assert ratio == pytest.approx(2 / 28)


def test_rollout_streams_match_frames(root, saved):
    recording, _, _ = saved
    table = pq.read_table(sorted((root / "data").glob("*/*.parquet")))
    frames = {
        name: table.column(name).to_numpy() for name in ("index", "frame_index", "episode_index", "class")
    }
    index, classes = indexed(recording, f"/{CLASS_ENTITY}", "Scalars:scalars", "index")
    assert index.tolist() == frames["index"].tolist()
    assert [c[0] for c in classes] == frames["class"].tolist()
    _, flag = indexed(recording, f"/{INTERVENTION_ENTITY}", "Scalars:scalars", "index")
    assert [f[0] for f in flag] == (frames["class"] == DataClass.INTV).astype(float).tolist()
    _, actions = indexed(recording, f"/{rollout_entity('action')}", "Scalars:scalars", "index")
    np.testing.assert_allclose(
        actions, np.stack(table.column("action").to_numpy(zero_copy_only=False)), rtol=1e-6
    )
    _, stamps = indexed(recording, f"/{rollout_entity(CAMERA)}", "VideoFrameReference:timestamp", "index")
    _, refs = indexed(recording, f"/{rollout_entity(CAMERA)}", "VideoFrameReference:video_reference", "index")
    episodes = pq.read_table(sorted((root / "meta" / "episodes").glob("*/*.parquet"))).to_pylist()
    start = {e["episode_index"]: e[f"videos/{CAMERA}/from_timestamp"] for e in episodes}
    expected_ns = [
        round((start[e] + f / FPS) * 1e9)
        for e, f in zip(frames["episode_index"], frames["frame_index"], strict=True)
    ]
    assert [s[0] for s in stamps] == expected_ns
    asset = static_row(recording, f"/{refs[0][0]}")
    video = rr.AssetVideo(contents=bytes(asset["AssetVideo:blob"][0]), media_type="video/mp4")
    assert set(expected_ns) <= set(video.read_frame_timestamps_nanos().tolist())
    assert bytes(asset["AssetVideo:blob"][0]) == (root / f"{refs[0][0]}.mp4").read_bytes()


def test_episode_and_round_selection(root, tmp_path):
    rrd = tmp_path / "sel.rrd"
    assert cli(["viz", f"--dataset.root={root}", "--episodes=[2,5]", "--rollout=false", f"--save={rrd}"]) == 0
    recording = rrd
    entities = entity_paths(rrd)
    assert {f"/{round_entity(1)}", f"/{round_entity(2)}"} <= entities
    assert f"/{round_entity(0)}" not in entities
    assert not any(e.startswith("/rollout") for e in entities)
    rows = static_row(recording, f"/{round_entity(1)}")
    assert len({round(c[1], 3) for c in rows["Boxes2D:centers"]}) == 1  # only episode 2 in round 1


def test_bad_selection_names_the_flag(root, tmp_path, capsys):
    assert cli(["viz", f"--dataset.root={root}", "--rounds=[7]", f"--save={tmp_path / 'x.rrd'}"]) == 1
    assert "--rounds" in capsys.readouterr().err
    assert (
        cli(
            [
                "viz",
                f"--dataset.root={root}",
                "--episodes=[0]",
                "--rounds=[1]",
                f"--save={tmp_path / 'x.rrd'}",
            ]
        )
        == 1
    )
    assert "select nothing" in capsys.readouterr().err
    assert cli(["viz", f"--dataset.root={root}", "--episodes=[99]", f"--save={tmp_path / 'x.rrd'}"]) == 1
    assert "--episodes" in capsys.readouterr().err
    assert cli(["viz", f"--dataset.root={root}", "--serve", f"--save={tmp_path / 'x.rrd'}"]) == 1


def bar_rows(fig, x: float) -> int:
    """Number of separate coloured bars crossed by a vertical line at data coordinate ``x``."""
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    pixels = np.asarray(canvas.buffer_rgba())[:, :, :3].astype(int)
    ax = fig.axes[0]
    col = int(ax.transData.transform((x, 0))[0])
    top, bottom = sorted(fig.bbox.height - ax.transData.transform([(x, y) for y in ax.get_ylim()])[:, 1])
    line = pixels[int(top) + 2 : int(bottom) - 2, col]
    coloured = (line.max(axis=1) - line.min(axis=1)) > 40
    coloured |= line.max(axis=1) < 200
    return int(np.count_nonzero(coloured[1:] & ~coloured[:-1]) + coloured[0])


def test_png_has_one_row_per_episode(root, saved):
    _, _, png = saved
    with Image.open(png) as image:
        assert image.format == "PNG" and image.width > 100 and image.height > 100
        assert np.asarray(image.convert("L")).std() > 0
    fig = timeline_figure(read_labels(root))
    assert len(fig.axes[0].get_yticks()) == len(EPISODES)
    assert bar_rows(fig, 0.5) == len(EPISODES)
    last = timeline_figure(read_labels(root), rounds=[2])
    assert bar_rows(last, 0.5) == sum(r == 2 for r, _, _ in EPISODES)


def layout_views(container) -> list:
    """Every view under ``container``, through nested containers and tabs."""
    views = []
    for item in container.contents:
        views += [item] if hasattr(item, "origin") else layout_views(item)
    return views


def view_origins(container) -> dict[str, str]:
    """Origin of every view under ``container``, by the view's class (e.g. ``TimeSeries``)."""
    return {str(view.origin): view.class_identifier for view in layout_views(container)}


def shown_entities(view) -> list[str]:
    """The entities a view draws: its listed contents, else its origin (with what lies under it)."""
    contents = view.contents if isinstance(view.contents, list) else [view.origin]
    return ["/" + str(entity).strip("/") for entity in contents]


def test_blueprint_lays_out_every_stream(root):
    series = series_features(LeRobotDatasetMetadata("local/rounds", root=root))
    episodes = read_episodes(root)
    metrics = workload_series(episodes)
    assert list(metrics) == list(WORKLOAD_METRICS)
    blueprint = viz_blueprint(metrics, [CAMERA], series, True, timeline_extent(episodes, TimelineLayout()))
    views = view_origins(blueprint.root_container)
    assert views.pop("timelines") == "2D"
    assert {views.pop(metric_entity(m)) for m in WORKLOAD_METRICS} == {"BarChart"}
    assert views.pop(rollout_entity(CAMERA)) == "2D"
    assert {views.pop(rollout_entity(k)) for k in series} == {"TimeSeries"}
    assert views == {"/": "TimeSeries"}  # class and intervention flag
    assert set(series) == {"observation.state", "action", "next.success"}
    assert blueprint.time_panel.timeline == "index"
    timelines_only = viz_blueprint({}, [CAMERA], series, False, timeline_extent(episodes, TimelineLayout()))
    assert "rollout" not in str(view_origins(timelines_only.root_container))


def test_every_view_of_the_default_layout_has_something_to_show(root, saved):
    """A view shows static data, or data on the time panel's timeline; a time-series view plots against
    that timeline only, so a series on another timeline would leave it empty."""
    recording, _, _ = saved
    episodes = read_episodes(root)
    series = series_features(LeRobotDatasetMetadata("local/rounds", root=root))
    blueprint = viz_blueprint(
        workload_series(episodes), [CAMERA], series, True, timeline_extent(episodes, TimelineLayout())
    )
    timeline, logged = blueprint.time_panel.timeline, entity_paths(recording)
    for view in layout_views(blueprint.root_container):
        for entity in shown_entities(view):
            assert any(path == entity or path.startswith(entity.rstrip("/") + "/") for path in logged), entity
            if view.class_identifier == "TimeSeries":
                frames, values = indexed(recording, entity, "Scalars:scalars", timeline)
                assert len(frames) == len(values) > 0, f"{view.name}: nothing on the {timeline} timeline"


def test_the_timelines_view_frames_every_row_and_the_round_names(root, saved):
    recording, _, _ = saved
    episodes = read_episodes(root)
    layout = TimelineLayout()
    (x0, x1), (y0, y1) = timeline_extent(episodes, layout)
    assert (x1 - x0) / (y1 - y0) == pytest.approx(layout.aspect)
    for r in np.unique(episodes.round):
        boxes = static_row(recording, f"/{round_entity(r)}")
        top = np.array(boxes["Boxes2D:centers"]) + np.array(boxes["Boxes2D:half_sizes"])
        bottom = np.array(boxes["Boxes2D:centers"]) - np.array(boxes["Boxes2D:half_sizes"])
        assert bottom.min(axis=0).tolist() >= [0.0, y0] and top[:, 1].max() <= y1
        assert top[:, 0].max() <= x1
        (name,) = static_row(recording, f"/{round_entity(r)}/label")["Points2D:labels"]
        assert name == ("round 0 (demonstrations)" if r == 0 else f"round {r}")


def test_image_cameras_are_logged_per_frame(tmp_path):
    root = write_image_episode(tmp_path / "images", frames=5)
    rrd = tmp_path / "images.rrd"
    assert cli(["viz", f"--dataset.root={root}", f"--save={rrd}"]) == 0
    index, blobs = indexed(rrd, "/rollout/observation.images.wrist", "EncodedImage:blob", "index")
    assert index.tolist() == list(range(5))
    brightness = [np.asarray(Image.open(io.BytesIO(bytes(b[0])))).mean() for b in blobs]
    assert brightness == sorted(brightness) and brightness[-1] - brightness[0] > 30
