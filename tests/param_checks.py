"""Checks of a task model's skill-parameter values (not only that something was filled).

A value must fit its type (3 finite numbers for a vector, a unit vector for a direction, an
axis or a normal, each of the four arm segments for Labanotation, a laterality of left/right);
a null must carry a reason that says what was missing, never the catch-all of a parameter no
daemon extracts; `filled_by_daemon` must say whether a daemon filled it.
"""

from __future__ import annotations

import math

from ites_agent.taskmodel import LABAN_DIRECTIONS, LABAN_SEGMENTS, SkillParameter, TaskModel

UNIT_VECTORS = ("_direction", "_axis", "surface_normal")
"""Parameter names (endings) whose vectors are unit directions."""
NO_DAEMON = "no daemon extracts this parameter"


def vector_ok(value) -> bool:
    """Three finite numbers."""
    return (isinstance(value, list) and len(value) == 3
            and all(isinstance(x, (int, float)) and math.isfinite(x) for x in value))


def check_parameter(task: str, name: str, p: SkillParameter) -> None:
    """Assert that one parameter's value (or its null) is right for its type and name."""
    where = f"{task}.{name}"
    p.check_value()  # the type: raises ValueError naming what is wrong
    if p.value is None:
        assert p.reason and NO_DAEMON not in p.reason, f"{where}: null with reason {p.reason!r}"
        assert not p.filled_by_daemon, f"{where}: null but filled_by_daemon"
        return
    assert p.reason is None, f"{where}: has a value and a reason {p.reason!r}"
    if p.type == "vector":
        assert vector_ok(p.value), f"{where}: {p.value!r}"
        if name.endswith(UNIT_VECTORS):
            norm = math.sqrt(sum(x * x for x in p.value))
            assert abs(norm - 1.0) < 1e-2, f"{where}: not a unit vector ({norm:.3f})"
    elif p.type == "vector list":
        assert p.value and all(vector_ok(v) for v in p.value), f"{where}: {p.value!r}"
    elif p.type == "labanotation":
        assert set(p.value) == set(LABAN_SEGMENTS), f"{where}: {sorted(p.value)}"
        dirs = list(p.value.values())
        assert all(d is None or d in LABAN_DIRECTIONS for d in dirs), f"{where}: {p.value}"
        assert any(d is not None for d in dirs), f"{where}: no arm segment has a direction"
    elif p.type == "float":
        assert math.isfinite(p.value), f"{where}: {p.value!r}"
    if name == "hand_laterality":
        assert p.value in ("left", "right"), f"{where}: {p.value!r}"
    if name.endswith("_angle") and p.type == "float":
        assert -360.0 <= p.value <= 360.0, f"{where}: {p.value!r}"


def check_task_model(model: TaskModel) -> None:
    """`check_parameter` on every parameter of every task."""
    for task in model.tasks:
        for name, p in task.parameters.items():
            check_parameter(task.task, name, p)
