"""A task model as a BehaviorTree.CPP v4 tree: what a robot-side executor loads directly.

Why BehaviorTree.CPP: it is what ROS 2 (Nav2, MoveIt task pipelines) and most robot stacks run
behaviours with, and Groot2 edits and monitors its trees. The tree is a `Sequence` with one
action node per task, in order; the node's ID is the task label (GRASP, PTG12...) and its
input ports are the task's skill parameters, as BT.CPP strings: a vector is "x;y;z" (what
BT.CPP's `convertFromString<std::vector<double>>` reads), a list of vectors is the same flat
list ("x1;y1;z1;x2;y2;z2", N x 3 row-major), a Labanotation pose is
"left_upper=...;right_upper=..." (an empty direction: not seen). A parameter the daemons could
not obtain is left off the node (the node model's default applies, as in BT.CPP), and why it is
empty is written in a comment before the node. The `TreeNodesModel` lists the node model of
every task in the catalogue, with its ports' types, defaults, units and frames, so Groot2 can
show and edit the tree and a C++ executor can declare matching `providedPorts()`.
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

from ites_agent.errors import ItesError
from ites_agent.private_files import atomic_write_text
from ites_agent.taskmodel import TASKS, ParamTemplate, Task, TaskModel

BTCPP_FORMAT = "4"
MAIN_TREE = "TaskModel"
#: BT.CPP port type per task-model parameter type (what a C++ node declares).
PORT_TYPES = {
    "vector": "std::vector<double>",
    "vector list": "std::vector<double>",
    "float": "double",
    "string": "std::string",
    "labanotation": "std::string",
    "object": "std::string",
}
VECTOR_SEP = ";"
LABAN_SEP = ";"
LABAN_EQ = "="


def _number(x: float | int) -> str:
    if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
        raise ValueError(f"not a finite number: {x!r}")
    return repr(float(x)) if isinstance(x, float) else str(x)


def to_port_string(kind: str, value: Any) -> str:
    """A parameter's value as the string a BT.CPP port holds."""
    if kind == "vector":
        return VECTOR_SEP.join(_number(c) for c in value)
    if kind == "vector list":
        return VECTOR_SEP.join(_number(c) for v in value for c in v)
    if kind == "float":
        return _number(value)
    if kind == "labanotation":
        return LABAN_SEP.join(f"{seg}{LABAN_EQ}{d or ''}" for seg, d in value.items())
    if kind == "string":
        return str(value)
    return json.dumps(value, ensure_ascii=False, sort_keys=True)


def from_port_string(kind: str, text: str) -> Any:
    """The inverse of `to_port_string` (for robot-side tools written in Python, and tests)."""
    if kind in ("vector", "vector list"):
        numbers = [float(x) for x in text.split(VECTOR_SEP)] if text else []
        if kind == "vector":
            return numbers
        if len(numbers) % 3:
            raise ValueError(f"a list of vectors needs 3 numbers each, got {len(numbers)}")
        return [numbers[i:i + 3] for i in range(0, len(numbers), 3)]
    if kind == "float":
        return float(text)
    if kind == "labanotation":
        pairs = (item.split(LABAN_EQ, 1) for item in text.split(LABAN_SEP) if item)
        return {seg: (d or None) for seg, d in pairs}
    if kind == "string":
        return text
    return json.loads(text)


def _describe(template: ParamTemplate) -> str:
    extra = [x for x in (template.unit and f"unit {template.unit}",
                         template.coordinate_system and f"{template.coordinate_system} frame",
                         template.type == "vector list" and "N x 3, row-major") if x]
    return template.description + (f" ({', '.join(extra)})" if extra else "")


def node_models() -> ET.Element:
    """The `TreeNodesModel`: one Action per task of the catalogue, its parameters as ports."""
    models = ET.Element("TreeNodesModel")
    for label, spec in TASKS.items():
        action = ET.SubElement(models, "Action", ID=label)
        for name, template in spec.parameters.items():
            attrs = {"name": name, "type": PORT_TYPES[template.type]}
            if template.default not in (None, [], ""):
                attrs["default"] = to_port_string(template.type, template.default)
            port = ET.SubElement(action, "input_port", attrs)
            port.text = _describe(template)
        ET.SubElement(action, "description").text = f"{spec.name} ({label})"
    return models


def _node_name(i: int, task: Task) -> str:
    said = (task.verbal_input or "").strip()
    return f"{i} {task.task}" + (f": {said}" if said else "")


def _action(i: int, task: Task) -> tuple[ET.Element, list[str]]:
    """The task's action node, and the names of its empty parameters with their reasons."""
    if task.task not in TASKS:
        raise ItesError(f"task {i}: {task.task} is not a task a robot can run")
    node = ET.Element(task.task, name=_node_name(i, task))
    empty = []
    catalogue = TASKS[task.task].parameters
    for name, param in task.parameters.items():
        if name not in catalogue:
            raise ItesError(f"task {i} ({task.task}): parameter {name!r} is not in the catalogue")
        if param.value is None:
            empty.append(f"{name}: {param.reason or 'empty'}")
            continue
        try:
            node.set(name, to_port_string(param.type, param.value))
        except (TypeError, ValueError, AttributeError) as exc:
            raise ItesError(f"task {i} ({task.task}): {name} cannot be a port ({exc})") from None
    return node, empty


def to_tree(model: TaskModel) -> ET.Element:
    """The whole document: the main tree (a Sequence of the tasks) and the node models."""
    root = ET.Element("root", BTCPP_format=BTCPP_FORMAT, main_tree_to_execute=MAIN_TREE)
    tree = ET.SubElement(root, "BehaviorTree", ID=MAIN_TREE)
    if model.rawdata_path:
        tree.append(ET.Comment(f" from {Path(model.rawdata_path).name} "))
    sequence = ET.SubElement(tree, "Sequence", name="task model")
    for i, task in enumerate(model.tasks, start=1):
        node, empty = _action(i, task)
        if empty:
            text = "; ".join(empty).replace("--", "- -")
            sequence.append(ET.Comment(f" {i} {task.task} empty: {text} "))
        sequence.append(node)
    root.append(node_models())
    return root


def to_xml(model: TaskModel) -> str:
    """The tree as BehaviorTree.CPP v4 XML text."""
    if not model.tasks:
        raise ItesError("the task model has no tasks: nothing for a robot to run")
    root = to_tree(model)
    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def export_bt(model: TaskModel, out: Path) -> Path:
    """Write the tree to `out` atomically; returns the path."""
    return atomic_write_text(out, to_xml(model))
