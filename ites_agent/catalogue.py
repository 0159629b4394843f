"""The task catalogue, read from `catalogue.toml`: the one place a task class is declared.

Why a data file: a new task class must not touch seven modules. Its label, names, reply words,
recognizer phrases, grasp-manipulation-release role, sequence priors, skill parameters and the
perception extraction each parameter needs are one `[tasks.LABEL]` entry; the task model's
contract (`taskmodel`), the task recognizer (`language.tasks`), the phrase lists
(`speech.vocabulary`), the sequence grammar (`language.sequence`) and the daemons
(`perception.daemons`) read them from here. `ITES_CATALOGUE=FILE` reads another file (a test
adds a toy task that way, in a process of its own).
"""

from __future__ import annotations

import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ites_agent.errors import ConfigError

CATALOGUE_FILE = Path(__file__).with_name("catalogue.toml")
ROLES = ("grasp", "release", "move", "pick", "place", "manipulation")
"""The roles of the grasp-manipulation-release grammar (grasp, release, move: one task each)."""


@dataclass(frozen=True)
class ParamTemplate:
    """What a skill parameter is: its type, default, frame and meaning, and who finds it."""

    type: str
    description: str
    default: Any = None
    coordinate_system: str | None = None
    unit: str | None = None
    filled_by_daemon: bool = True
    extraction: str | None = None
    """The perception daemon's extraction that finds it (None: the common ones, always found)."""


@dataclass(frozen=True)
class TaskSpec:
    """One entry of the task catalogue."""

    label: str
    name: str
    words: tuple[str, ...]
    specific: dict[str, ParamTemplate] = field(default_factory=dict)
    spoken_name: str = ""
    phrases: tuple[str, ...] = ()
    role: str = "manipulation"
    motion: tuple[str, str] | None = None
    """("open" | "close", "slide" | "hinge") for the tasks the object's kind decides between."""
    after: dict[str, float] = field(default_factory=dict)

    @property
    def parameters(self) -> dict[str, ParamTemplate]:
        """Common parameters first, then the task's own, in a fixed order."""
        return {**COMMON_PARAMETERS, **self.specific}

    @property
    def extractions(self) -> tuple[str, ...]:
        """The distinct extractions its own parameters need, in parameter order."""
        return tuple(dict.fromkeys(p.extraction for p in self.specific.values() if p.extraction))


_KINDS: dict[str, dict[str, Any]] = {
    "position": {"type": "vector", "default": [0.0, 0.0, 0.0], "coordinate_system": "camera",
                 "unit": "m"},
    "direction": {"type": "vector", "default": [0.0, 0.0, 0.0], "coordinate_system": "camera"},
    "trajectory": {"type": "vector list", "default": [], "coordinate_system": "camera",
                   "unit": "m",
                   "description": "the hand positions along the segment (smoothed, outliers "
                                  "removed)"},
}


def _template(where: str, raw: dict[str, Any]) -> ParamTemplate:
    raw = dict(raw)
    kind = raw.pop("kind", None)
    if kind is not None and kind not in _KINDS:
        raise ValueError(f"{where}: kind {kind!r} is none of {', '.join(_KINDS)}")
    merged = {**_KINDS.get(kind, {}), **raw}
    try:
        return ParamTemplate(**merged)
    except TypeError as exc:
        raise ValueError(f"{where}: {exc}") from None


def _task(label: str, raw: dict[str, Any]) -> TaskSpec:
    where = f"tasks.{label}"
    role = raw.get("role", "manipulation")
    if role not in ROLES:
        raise ValueError(f"{where}: role {role!r} is none of {', '.join(ROLES)}")
    motion = raw.get("motion")
    if motion is not None and (len(motion) != 2 or motion[0] not in ("open", "close")
                               or motion[1] not in ("slide", "hinge")):
        raise ValueError(f"{where}: motion must be [open|close, slide|hinge], got {motion}")
    params = {name: _template(f"{where}.parameters.{name}", p)
              for name, p in raw.get("parameters", {}).items()}
    return TaskSpec(
        label=label, name=raw["name"], words=tuple(raw.get("words", ())), specific=params,
        spoken_name=raw.get("spoken_name", raw["name"]), phrases=tuple(raw.get("phrases", ())),
        role=role, motion=tuple(motion) if motion else None,
        after={k: float(v) for k, v in raw.get("after", {}).items()},
    )


def load(path: Path) -> tuple[dict[str, ParamTemplate], dict[str, TaskSpec]]:
    """(common parameters, tasks by label) of a catalogue file; a bad one is a one-line error."""
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
        common = {name: _template(f"common.{name}", p) for name, p in raw["common"].items()}
        tasks = {label: _task(label, t) for label, t in raw["tasks"].items()}
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the task catalogue ({exc.strerror})") from None
    except (tomllib.TOMLDecodeError, KeyError, ValueError, TypeError) as exc:
        problem = f"missing {exc}" if isinstance(exc, KeyError) else str(exc)
        raise ConfigError(f"{path}: bad task catalogue ({problem})") from None
    for role in ("grasp", "release", "move"):
        found = [t.label for t in tasks.values() if t.role == role]
        if len(found) != 1:
            raise ConfigError(f"{path}: bad task catalogue (role {role} needs exactly one task, "
                              f"has {found or 'none'})")
    return common, tasks


def catalogue_file() -> Path:
    """The catalogue this process reads: `ITES_CATALOGUE`, else the packaged one."""
    env = os.environ.get("ITES_CATALOGUE")
    return Path(env) if env else CATALOGUE_FILE


COMMON_PARAMETERS, TASKS = load(catalogue_file())
TASK_LABELS: tuple[str, ...] = tuple(TASKS)


def label_of(role: str) -> str:
    """The one task of `role` grasp, release or move (GRASP, RELEASE, PTG12 in the paper's)."""
    return next(t.label for t in TASKS.values() if t.role == role)


GRASP = label_of("grasp")
RELEASE = label_of("release")
MOVE = label_of("move")
