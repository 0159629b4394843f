"""The task model: the catalogue of tasks, their skill-parameter templates, and the JSON contract.

The task model is what a robot-side decoder executes, so its JSON stays compatible with the
reference implementation (`_task`, per-parameter `value`/`default`/`type`/...), and reading also
accepts the reference's files (a bare list of tasks, a single task, `"source": "demostration"`).
Writing is deterministic: a model written, read and written again is byte-identical.

Skill parameter `type`s: `string`, `float`, `vector` (3 numbers), `vector list` (a list of
vectors), `labanotation` (an object mapping the four arm segments `left_upper`, `left_lower`,
`right_upper`, `right_lower` to one of the 26 direction names, or null), `object` (free JSON).
"""

from __future__ import annotations

import functools
import json
import math
from pathlib import Path
from typing import Any

import jsonschema
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from ites_agent.catalogue import (  # the catalogue's names, re-exported for the contract's users
    COMMON_PARAMETERS,  # noqa: F401
    TASK_LABELS,
    TASKS,
    ParamTemplate,  # noqa: F401
    TaskSpec,  # noqa: F401
)
from ites_agent.errors import TaskModelError
from ites_agent.session import atomic_write_text

FORMAT_VERSION = "2.0"
PARAM_TYPES = ("string", "float", "vector", "vector list", "labanotation", "object")
COORDINATE_SYSTEMS = ("camera", "world", "user", "body", "image")
SOURCES = ("demonstration", "verbal", "default", "user", "inherited")

LABAN_SEGMENTS = ("left_upper", "left_lower", "right_upper", "right_lower")
LABAN_AZIMUTHS = (
    "forward", "right-forward", "right", "right-backward",
    "backward", "left-backward", "left", "left-forward",
)
LABAN_LEVELS = ("high", "middle", "low")
#: The 26 Labanotation directions: 8 azimuths x 3 levels, plus straight up and down.
LABAN_DIRECTIONS = tuple(f"{a}-{lv}" for lv in LABAN_LEVELS for a in LABAN_AZIMUTHS) + (
    "place-high",
    "place-low",
)

GRASP_TYPES = {
    "AdductedThumb": "Power",
    "ExtensionType": "Power",
    "LargeDiameter": "Power",
    "MediumWrap": "Power",
    "PowerDisk": "Power",
    "PowerSphere": "Power",
    "PrecisionSphere": "Precision",
    "Prismatic_2-finger": "Precision",
    "Prismatic_3-finger": "Precision",
    "Prismatic_4-finger": "Precision",
    "Sphere_4-finger": "Precision",
    "Tripod": "Precision",
}
"""The 12 grasp types of the reference, each mapped to its family (Power, Precision; Hook is a
family the detector may also report for hooked fingers)."""


# The catalogue itself (tasks, their parameters and what finds them) is ites_agent/catalogue.toml,
# read by ites_agent/catalogue.py; TASKS, TASK_LABELS, TaskSpec... are imported from there.
#: Labels that are not tasks: talk that is no step, and a step that could not be recognized.
NON_TASK_LABELS = ("NONE", "UNKNOWN")
END = "END"


#: Frame lists a trajectory's value carries (`SkillParameter`), each of frame numbers.
FRAME_LISTS = ("frames", "interpolated_frames", "rejected_frames", "missing_frames")


class SkillParameter(BaseModel):
    """One skill parameter; `value` null means the daemon could not obtain it (see `reason`).

    A daemon may add fields that say how it obtained the value (extra fields are kept). The
    Labanotation daemon adds `frame` (the frame the pose was read from), `pose` (`detector` or
    `region search`: how the body was found) and, when some of the value's body segments are
    estimates, `estimated`: {segment: why} (e.g. the upper arm whose shoulder is out of view).
    A trajectory lists its frames (`FRAME_LISTS`): those the hand was found in, those filled
    in on the line between two neighbours where the picture was still, those whose detection
    was rejected as an outlier, and those without a hand.
    """

    model_config = ConfigDict(extra="allow")

    value: Any = None
    default: Any = None
    type: str
    coordinate_system: str | None = None
    unit: str | None = None
    description: str = ""
    filled_by_daemon: bool = False
    reason: str | None = None
    source: str | None = None

    @field_validator("source", mode="before")
    @classmethod
    def _fix_reference_spelling(cls, v: Any) -> Any:
        """The reference wrote `demostration`; read it, write `demonstration`."""
        return "demonstration" if v == "demostration" else v

    @field_validator("type")
    @classmethod
    def _known_type(cls, v: str) -> str:
        if v not in PARAM_TYPES:
            raise ValueError(f"unknown type {v!r} (one of {', '.join(PARAM_TYPES)})")
        return v

    def check_value(self) -> None:
        """Raise ValueError when `value` (or `default`) does not fit `type`."""
        for what in ("value", "default"):
            problem = _type_problem(self.type, getattr(self, what))
            if problem:
                raise ValueError(f"{what} {problem}")

    def to_json(self) -> dict[str, Any]:
        """Keys in a fixed order; optional keys only when set."""
        out: dict[str, Any] = {"value": self.value, "default": self.default, "type": self.type}
        for key in ("coordinate_system", "unit"):
            if getattr(self, key) is not None:
                out[key] = getattr(self, key)
        out["description"] = self.description
        out["filled_by_daemon"] = self.filled_by_daemon
        for key in ("reason", "source"):
            if getattr(self, key) is not None:
                out[key] = getattr(self, key)
        out.update(self.model_extra or {})
        return out


def _is_number(x: Any) -> bool:
    """A finite int or float: NaN and infinities are not JSON (a daemon's NaN must be null)."""
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _is_vector(x: Any) -> bool:
    return isinstance(x, list) and len(x) == 3 and all(_is_number(c) for c in x)


def _type_problem(kind: str, value: Any) -> str | None:
    """Why `value` does not fit `kind`, or None when it does (null always fits)."""
    if value is None:
        return None
    if kind == "vector" and not _is_vector(value):
        return "must be a vector of 3 numbers"
    if kind == "vector list" and not (
        isinstance(value, list) and all(_is_vector(v) for v in value)
    ):
        return "must be a list of vectors of 3 numbers"
    if kind == "float" and not _is_number(value):
        return "must be a number"
    if kind == "string" and not isinstance(value, str):
        return "must be a string"
    if kind == "labanotation":
        if not isinstance(value, dict):
            return "must be an object of arm segments"
        for seg, direction in value.items():
            if seg not in LABAN_SEGMENTS:
                return f"has unknown arm segment {seg!r}"
            if direction is not None and direction not in LABAN_DIRECTIONS:
                return f"has unknown direction {direction!r} for {seg}"
    return None


class SegmentRef(BaseModel):
    """Where in the recording a task was shown."""

    start_frame: int
    end_frame: int
    start_s: float
    end_s: float


class Task(BaseModel):
    """One step of the task model."""

    task: str
    segment: SegmentRef | None = None
    verbal_input: str | None = None
    recognition: dict[str, Any] | None = None
    meta: dict[str, Any] = Field(default_factory=dict)
    """Other `_`-prefixed metadata, kept as read."""
    parameters: dict[str, SkillParameter] = Field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"_task": self.task}
        if self.segment is not None:
            out["_segment"] = self.segment.model_dump()
        if self.verbal_input is not None:
            out["_verbal_input"] = self.verbal_input
        if self.recognition is not None:
            out["_recognition"] = self.recognition
        out.update(self.meta)
        for name, param in self.parameters.items():
            out[name] = param.to_json()
        return out


class TaskModel(BaseModel):
    """A sequence of tasks with skill parameters (the trailing END is implicit)."""

    version: str = FORMAT_VERSION
    rawdata_path: str | None = None
    tasks: list[Task] = Field(default_factory=list)
    meta: dict[str, Any] = Field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"version": self.version}
        if self.rawdata_path is not None:
            out["rawdata_path"] = self.rawdata_path
        out.update(self.meta)
        out["task_models"] = [t.to_json() for t in self.tasks] + [{"_task": END}]
        return out

    def dumps(self) -> str:
        """The JSON text, deterministic (2-space indent, UTF-8, trailing newline)."""
        try:
            return json.dumps(self.to_json(), indent=2, ensure_ascii=False,
                              allow_nan=False) + "\n"
        except ValueError:
            raise TaskModelError("task model: a value is not a finite number (NaN or "
                                 "infinity), which JSON cannot hold") from None

    def write(self, path: str | Path) -> Path:
        """Write atomically (a reader never sees half a file)."""
        self.validate_model()
        text = self.dumps()
        _check_schema(json.loads(text))
        return atomic_write_text(Path(path), text)

    def validate_model(self) -> None:
        """Raise TaskModelError naming the task and field when anything breaks the contract."""
        for i, task in enumerate(self.tasks, start=1):
            if task.task not in TASKS and task.task not in NON_TASK_LABELS:
                raise TaskModelError(f"task {i}: unknown task {task.task!r}")
            for name, param in task.parameters.items():
                try:
                    param.check_value()
                except ValueError as exc:
                    raise TaskModelError(f"task {i} ({task.task}): {name}: {exc}") from None


def new_task(label: str, **meta: Any) -> Task:
    """A task of `label` with every template parameter at null (to be filled)."""
    if label not in TASKS:
        raise TaskModelError(f"unknown task {label!r} (one of {', '.join(TASK_LABELS)})")
    params = {
        name: SkillParameter(
            value=None,
            default=tpl.default,
            type=tpl.type,
            coordinate_system=tpl.coordinate_system,
            unit=tpl.unit,
            description=tpl.description,
            filled_by_daemon=False,
        )
        for name, tpl in TASKS[label].parameters.items()
    }
    return Task(task=label, parameters=params, **meta)


def inherit_parameters(tasks: list[Task]) -> None:
    """Fill parameters that follow from neighbouring tasks, in place.

    A task's start_position, when its own daemon found none, is the previous task's
    end_position; a GRASP's prepre_grasp_position is where the approach (PTG12) before it began.
    """
    for prev, task in zip(tasks, tasks[1:], strict=False):
        start, end = task.parameters["start_position"], prev.parameters["end_position"]
        if start.value is None and end.value is not None:
            start.value, start.coordinate_system = end.value, end.coordinate_system
            start.source, start.reason = "inherited", None
        if task.task == "GRASP" and prev.task == "PTG12":
            pre, src = task.parameters["prepre_grasp_position"], prev.parameters["start_position"]
            if pre.value is None and src.value is not None:
                pre.value, pre.coordinate_system = src.value, src.coordinate_system
                pre.source, pre.reason = "inherited", None


def _task_from_json(raw: Any, index: int) -> Task | None:
    if not isinstance(raw, dict):
        raise TaskModelError(f"task {index}: must be a JSON object")
    label = raw.get("_task")
    if not isinstance(label, str):
        raise TaskModelError(f"task {index}: missing _task")
    if label == END:
        return None
    if label not in TASKS and label not in NON_TASK_LABELS:
        raise TaskModelError(f"task {index}: unknown task {label!r}")
    meta = {k: v for k, v in raw.items() if k.startswith("_")}
    params: dict[str, SkillParameter] = {}
    for name, value in raw.items():
        if name.startswith("_"):
            continue
        if not isinstance(value, dict):
            raise TaskModelError(f"task {index} ({label}): {name}: must be an object")
        try:
            param = SkillParameter.model_validate(value)
            param.check_value()
        except ValidationError as exc:
            err = exc.errors()[0]
            where = ".".join(str(p) for p in err["loc"])
            raise TaskModelError(f"task {index} ({label}): {name}.{where}: {err['msg']}") from None
        except ValueError as exc:
            raise TaskModelError(f"task {index} ({label}): {name}: {exc}") from None
        params[name] = param
    try:
        segment = SegmentRef.model_validate(meta.pop("_segment")) if "_segment" in meta else None
    except ValidationError as exc:
        raise TaskModelError(f"task {index} ({label}): _segment: {exc.errors()[0]['msg']}") from None
    return Task(
        task=label,
        segment=segment,
        verbal_input=meta.pop("_verbal_input", None),
        recognition=meta.pop("_recognition", None),
        meta={k: v for k, v in meta.items() if k != "_task"},
        parameters=params,
    )


def from_json(data: Any) -> TaskModel:
    """A TaskModel from our JSON or the reference's (a list of tasks, or one task)."""
    if isinstance(data, list):
        data = {"task_models": data}
    elif isinstance(data, dict) and "_task" in data:
        data = {"task_models": [data]}
    if not isinstance(data, dict) or not isinstance(data.get("task_models"), list):
        raise TaskModelError("not a task model: expected an object with a task_models list")
    tasks = []
    for i, raw in enumerate(data["task_models"], start=1):
        task = _task_from_json(raw, i)
        if task is not None:
            tasks.append(task)
    meta = {k: v for k, v in data.items() if k not in ("version", "rawdata_path", "task_models")}
    return TaskModel(
        version=str(data.get("version", FORMAT_VERSION)),
        rawdata_path=data.get("rawdata_path"),
        tasks=tasks,
        meta=meta,
    )


def read(path: str | Path) -> TaskModel:
    """Read a task-model file; errors name the file, the task and the field."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise TaskModelError(f"{path}: file not found") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise TaskModelError(f"{path}: not valid JSON ({exc})") from None
    try:
        return from_json(data)
    except TaskModelError as exc:
        raise TaskModelError(f"{path}: {exc}") from None


# ---------------------------------------------------------------------------------------------
# JSON Schema


def _value_schema(kind: str) -> dict[str, Any]:
    number = {"type": "number"}
    vector = {"type": "array", "items": number, "minItems": 3, "maxItems": 3}
    schemas: dict[str, dict[str, Any]] = {
        "string": {"type": ["string", "null"]},
        "float": {"type": ["number", "null"]},
        "vector": {"oneOf": [{"type": "null"}, vector]},
        "vector list": {"oneOf": [{"type": "null"}, {"type": "array", "items": vector}]},
        "labanotation": {
            "oneOf": [
                {"type": "null"},
                {
                    "type": "object",
                    "propertyNames": {"enum": list(LABAN_SEGMENTS)},
                    "additionalProperties": {
                        "oneOf": [{"type": "null"}, {"enum": list(LABAN_DIRECTIONS)}]
                    },
                },
            ]
        },
        "object": {},
    }
    return schemas[kind]


@functools.lru_cache(maxsize=1)
def _schema_validator() -> jsonschema.Draft202012Validator:
    return jsonschema.Draft202012Validator(json_schema())


def _check_schema(data: dict[str, Any]) -> None:
    """TaskModelError naming the task and field where `data` breaks the schema.

    Why at write time as well as `validate_model`: the schema is the contract a robot-side
    decoder reads by, and it says more than the value types (the coordinate systems, the
    sources, frame numbers); a file that breaks it must never be written.
    """
    error = next(iter(_schema_validator().iter_errors(data)), None)
    if error is None:
        return
    where = list(error.absolute_path)
    if len(where) >= 2 and where[0] == "task_models" and isinstance(where[1], int):
        task = data["task_models"][where[1]]
        field = ".".join(str(p) for p in where[2:]) or "_task"
        raise TaskModelError(f"task {where[1] + 1} ({task.get('_task')}): {field}: "
                             f"{error.message[:120]}")
    raise TaskModelError(f"task model: {'.'.join(map(str, where)) or 'top'}: "
                         f"{error.message[:120]}")


def json_schema() -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of a task-model file."""
    typed = [
        {
            "if": {"properties": {"type": {"const": kind}}, "required": ["type"]},
            "then": {"properties": {"value": _value_schema(kind), "default": _value_schema(kind)}},
        }
        for kind in PARAM_TYPES
    ]
    frames = {"type": "array", "items": {"type": "integer", "minimum": 0}}
    skill_parameter = {
        "type": "object",
        "required": ["value", "type"],
        "properties": {
            "value": {},
            "default": {},
            "type": {"enum": list(PARAM_TYPES)},
            "coordinate_system": {"enum": list(COORDINATE_SYSTEMS)},
            "unit": {"type": "string"},
            "description": {"type": "string"},
            "filled_by_daemon": {"type": "boolean"},
            "reason": {"type": "string"},
            "source": {"enum": list(SOURCES) + ["demostration"]},
            "frame": {"type": "integer", "minimum": 0},
            "pose": {"enum": ["detector", "region search"]},
            "estimated": {"type": "object", "additionalProperties": {"type": "string"}},
            **{name: frames for name in FRAME_LISTS},
        },
        "allOf": typed,
    }
    segment = {
        "type": "object",
        "required": ["start_frame", "end_frame", "start_s", "end_s"],
        "properties": {
            "start_frame": {"type": "integer", "minimum": 0},
            "end_frame": {"type": "integer", "minimum": 0},
            "start_s": {"type": "number", "minimum": 0},
            "end_s": {"type": "number", "minimum": 0},
        },
    }
    task = {
        "type": "object",
        "required": ["_task"],
        "properties": {
            "_task": {"enum": [*TASK_LABELS, *NON_TASK_LABELS, END]},
            "_segment": {"$ref": "#/$defs/segment"},
            "_verbal_input": {"type": "string"},
            "_recognition": {"type": "object"},
        },
        "patternProperties": {"^[^_]": {"$ref": "#/$defs/skill_parameter"}},
    }
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": "https://github.com/ites-agent/ites-agent/taskmodel.schema.json",
        "title": "ITES task model",
        "description": "A sequence of tasks with skill parameters that a robot-side decoder executes.",
        "type": "object",
        "required": ["task_models"],
        "properties": {
            "version": {"type": "string"},
            "rawdata_path": {"type": "string"},
            "task_models": {"type": "array", "items": {"$ref": "#/$defs/task"}},
        },
        "$defs": {"task": task, "skill_parameter": skill_parameter, "segment": segment},
    }


SCHEMA_FILE = Path(__file__).with_name("taskmodel.schema.json")
