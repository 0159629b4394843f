"""The batch's dataset view: one Parquet table of every encoded step, and of every failure.

Why one table: a lab that encoded a thousand demonstrations asks questions across them ("which
GRASPs were recognized below 0.8?", "how often is the end position missing, and why?") with
pandas, DuckDB or Ray Data, not by opening a thousand JSON files. One row per task of each done
recording; one row per failed recording (task null, its error set), so nothing drops out of
sight. Parameters a robot needs most have their own columns; all of them, with the reasons of
the empty ones, are in `parameters_json`.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from ites_agent import taskmodel
from ites_agent.batch.jobs import JobResult
from ites_agent.private_files import atomic_write_bytes

DATASET_FILE = "steps.parquet"

SCHEMA = pa.schema([
    ("recording", pa.string()),
    ("recording_key", pa.string()),
    ("status", pa.string()),
    ("step", pa.int32()),
    ("task", pa.string()),
    ("confidence", pa.float64()),
    ("start_frame", pa.int64()),
    ("end_frame", pa.int64()),
    ("start_s", pa.float64()),
    ("end_s", pa.float64()),
    ("transcript", pa.string()),
    ("object", pa.string()),
    ("hand_laterality", pa.string()),
    ("grasp_type", pa.string()),
    ("start_position", pa.list_(pa.float64())),
    ("end_position", pa.list_(pa.float64())),
    ("n_parameters", pa.int32()),
    ("n_empty", pa.int32()),
    ("empty_parameters", pa.list_(pa.string())),
    ("parameters_json", pa.string()),
    ("error", pa.string()),
    ("taskmodel", pa.string()),
])


def _value(task: taskmodel.Task, name: str) -> Any:
    param = task.parameters.get(name)
    return None if param is None else param.value


def _vector(value: Any) -> list[float] | None:
    if isinstance(value, list) and all(isinstance(x, int | float) for x in value):
        return [float(x) for x in value]
    return None


def _text(value: Any) -> str | None:
    return value if isinstance(value, str) else None


def rows_of(result: JobResult) -> list[dict[str, Any]]:
    """The table's rows for one job: one per task, or one for a failure."""
    base = {"recording": result.video, "recording_key": result.key, "status": result.status,
            "error": result.error, "taskmodel": result.taskmodel}
    if result.status == "failed" or result.taskmodel is None:
        return [dict(base, status="failed")]
    model = taskmodel.read(result.taskmodel)
    rows = []
    for i, task in enumerate(model.tasks, start=1):
        seg = task.segment
        empty = [n for n, p in task.parameters.items() if p.value is None]
        rows.append(dict(
            base,
            step=i,
            task=task.task,
            confidence=(task.recognition or {}).get("confidence"),
            start_frame=seg.start_frame if seg else None,
            end_frame=seg.end_frame if seg else None,
            start_s=seg.start_s if seg else None,
            end_s=seg.end_s if seg else None,
            transcript=task.verbal_input,
            object=_text(_value(task, "target_object_name")),
            hand_laterality=_text(_value(task, "hand_laterality")),
            grasp_type=_text(_value(task, "grasp_type")),
            start_position=_vector(_value(task, "start_position")),
            end_position=_vector(_value(task, "end_position")),
            n_parameters=len(task.parameters),
            n_empty=len(empty),
            empty_parameters=empty,
            parameters_json=json.dumps({n: p.to_json() for n, p in task.parameters.items()},
                                       ensure_ascii=False),
        ))
    return rows


def write_dataset(results: list[JobResult], out: Path) -> Path:
    """Write `out/steps.parquet` atomically (temp file, fsync, rename); returns its path."""
    rows = [row for result in results for row in rows_of(result)]
    table = pa.Table.from_pylist(rows, schema=SCHEMA)
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    return atomic_write_bytes(out / DATASET_FILE, sink.getvalue().to_pybytes())
