"""What the tests read back from an ``.rrd`` file, with either rerun-sdk the two LeRobots bring.

rerun-sdk < 0.27 (LeRobot 0.4.4) reads recordings through ``rerun.dataframe``; the 0.38+ line that
LeRobot 0.7 needs dropped that module for the chunk readers of ``rerun.chunk``. Both give columns
named ``Archetype:field``; these helpers return the same values from either.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

try:
    import rerun.dataframe as rdf
except ImportError:
    rdf = None


def _chunks(rrd: Path) -> list[tuple[str, bool, dict[str, list]]]:
    """(entity path, static, columns) of every chunk of the file's recording (rerun.chunk)."""
    from rerun.chunk import RrdReader

    return [
        (chunk.entity_path, chunk.is_static, chunk.to_record_batch().to_pydict())
        for chunk in RrdReader(rrd).stream()
    ]


def entity_paths(rrd: Path) -> set[str]:
    """The entity paths that hold at least one component."""
    if rdf is not None:
        return {str(c.entity_path) for c in rdf.load_recording(rrd).schema().component_columns()}
    return {path for path, _, columns in _chunks(rrd) if any(":" in name for name in columns)}


def static_row(rrd: Path, entity: str) -> dict:
    """The static components of ``entity``: ``Archetype:field`` -> value."""
    if rdf is not None:
        table = rdf.load_recording(rrd).view(index=None, contents=entity).select().read_all()
        return {
            name.split(":", 1)[1]: table.column(name)[0].as_py() for name in table.column_names if ":" in name
        }
    row: dict = {}
    for path, static, columns in _chunks(rrd):
        if path == entity and static:
            row.update({name: values[-1] for name, values in columns.items() if ":" in name})
    return row


def indexed(rrd: Path, entity: str, component: str, index: str) -> tuple[np.ndarray, list]:
    """The values of ``entity``'s ``component`` on timeline ``index``, in timeline order."""
    if rdf is not None:
        table = rdf.load_recording(rrd).view(index=index, contents=entity).select().read_all()
        return table.column(index).to_numpy(), table.column(f"{entity}:{component}").to_pylist()
    rows: dict[int, object] = {}
    for path, static, columns in _chunks(rrd):
        if path == entity and not static and index in columns and component in columns:
            rows.update(zip(columns[index], columns[component], strict=True))
    times = sorted(rows)
    return np.asarray(times), [rows[t] for t in times]
