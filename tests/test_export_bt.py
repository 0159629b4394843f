"""`ites export bt`: the task model as a BehaviorTree.CPP v4 tree, loaded by the real library.

BehaviorTree.CPP itself (the `behaviortreepy` binding of its C++ factory) reads each exported
tree: its XML parser checks the document (BTCPP_format 4, the main tree, every node a registered
type) and its factory reads every node's ports. The binding registers Python actions without
declared ports (it has no providedPorts API), so to tick the tree in BT.CPP the test swaps each
action element for a SubTree of the same ID with the same attributes: BT.CPP then delivers each
port's literal value into that node's blackboard, where the Python action reads it back.
"""

from __future__ import annotations

import json
import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest

from ites_agent import taskmodel
from ites_agent.errors import ItesError
from ites_agent.export import bt
from ites_agent.taskmodel import TASKS, SegmentRef, TaskModel, new_task

behaviortreepy = pytest.importorskip("behaviortreepy", reason="behaviortreepy is not installed")


def _model() -> TaskModel:
    """A small task model with every kind of parameter value, some left empty."""
    grasp = new_task("GRASP", segment=SegmentRef(start_frame=0, end_frame=30, start_s=0.0,
                                                 end_s=1.0), verbal_input="Grasp the cup.")
    grasp.parameters["hand_laterality"].value = "right"
    grasp.parameters["start_position"].value = [0.1, -0.2, 0.9]
    grasp.parameters["grasp_type"].value = "MediumWrap"
    grasp.parameters["target_object_name"].value = "cup"
    grasp.parameters["start_laban"].value = {"left_upper": None, "left_lower": None,
                                             "right_upper": "forward-low",
                                             "right_lower": "forward-middle"}
    grasp.parameters["end_position"].reason = "no right hand found in frames 28-30"
    bring = new_task("PTG12", verbal_input="Bring it over the tray.")
    bring.parameters["hand_trajectory"].value = [[0.1, 0.2, 0.3], [0.15, 0.25, 0.35]]
    hinge = new_task("PTG51", verbal_input="Open the door.")
    hinge.parameters["rotation_angle"].value = 87.5
    hinge.parameters["rotation_axis"].value = [0.0, 0.0, 1.0]
    return TaskModel(rawdata_path="/data/demo.webm", tasks=[grasp, bring, hinge])


def _with_subtrees(xml: str) -> tuple[str, list[str]]:
    """The tree with each action swapped for a SubTree of its ID (see the module docstring),
    one inner tree per task ID whose only node is the registered action `<ID>_run`."""
    root = ET.fromstring(xml)
    sequence = root.find("BehaviorTree/Sequence")
    ids = []
    for node in list(sequence):
        if not isinstance(node.tag, str):  # a comment
            continue
        node.attrib = {"ID": node.tag, **node.attrib}
        ids.append(node.tag)
        node.tag = "SubTree"
    root.remove(root.find("TreeNodesModel"))
    for task_id in sorted(set(ids)):
        inner = ET.SubElement(root, "BehaviorTree", ID=task_id)
        ET.SubElement(inner, f"{task_id}_run")
    return ET.tostring(root, encoding="unicode"), ids


def load_in_btcpp(xml: str) -> list[tuple[str, dict[str, str]]]:
    """Load `xml` with BehaviorTree.CPP's factory, tick it; returns (task, ports) per tick."""
    factory = behaviortreepy.BehaviorTreeFactory()
    for label in TASKS:
        factory.register_simple_action(label, lambda node: behaviortreepy.NodeStatus.SUCCESS)
    factory.register_behavior_tree_from_text(xml)  # the real parser checks the document
    assert factory.registered_behavior_trees() == [bt.MAIN_TREE]
    with pytest.raises(RuntimeError, match=r"a port with name \[\w+\] is found in the XML"):
        factory.create_tree(bt.MAIN_TREE)  # the factory reads the ports (none declared here)

    ticked: list[tuple[str, dict[str, str]]] = []
    factory = behaviortreepy.BehaviorTreeFactory()
    wrapped, ids = _with_subtrees(xml)
    for task_id in set(ids):
        def tick(node, task_id=task_id):
            board = node.config().blackboard
            ticked.append((task_id, {k: board.get_string(k) for k in board.get_keys()}))
            return behaviortreepy.NodeStatus.SUCCESS

        factory.register_simple_action(f"{task_id}_run", tick)
    tree = factory.create_tree_from_text(wrapped)
    assert tree.tick_while_running() == behaviortreepy.NodeStatus.SUCCESS
    return ticked


def check_tree(xml: str, model: TaskModel) -> None:
    """Every task is a node in order, every parameter with a value is a port of that node with
    that value, and every port is declared in the node's model (the structure Groot2 needs)."""
    root = ET.fromstring(xml)
    assert root.tag == "root" and root.get("BTCPP_format") == "4"
    assert root.get("main_tree_to_execute") == bt.MAIN_TREE
    trees = root.findall("BehaviorTree")
    assert [t.get("ID") for t in trees] == [bt.MAIN_TREE]
    sequences = list(trees[0].iter("Sequence"))
    assert len(sequences) == 1
    nodes = [n for n in sequences[0] if isinstance(n.tag, str)]
    models = {a.get("ID"): a for a in root.find("TreeNodesModel").findall("Action")}
    assert set(models) == set(TASKS)
    assert [n.tag for n in nodes] == [t.task for t in model.tasks]
    for node, task in zip(nodes, model.tasks, strict=True):
        declared = {p.get("name"): p for p in models[task.task].findall("input_port")}
        assert set(declared) == set(TASKS[task.task].parameters)
        ports = {k: v for k, v in node.attrib.items() if k != "name"}
        assert set(ports) <= set(declared), f"{task.task}: undeclared ports"
        for name, param in task.parameters.items():
            if param.value is None:
                assert name not in ports
                continue
            got = bt.from_port_string(param.type, ports[name])
            assert got == param.value, f"{task.task}.{name}: {ports[name]!r}"
            assert declared[name].get("type") == bt.PORT_TYPES[param.type]

    ticked = load_in_btcpp(xml)
    assert [t for t, _ in ticked] == [t.task for t in model.tasks]
    for (_, ports), task in zip(ticked, model.tasks, strict=True):
        want = {n: bt.to_port_string(p.type, p.value) for n, p in task.parameters.items()
                if p.value is not None}
        assert {k: v for k, v in ports.items() if k != "name"} == want


def test_tree_of_a_task_model_loads_in_behaviortree_cpp():
    model = _model()
    check_tree(bt.to_xml(model), model)


def test_port_strings_are_what_btcpp_reads():
    assert bt.to_port_string("vector", [0.1, 0.2, 0.9]) == "0.1;0.2;0.9"
    assert bt.to_port_string("vector list", [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]) == \
        "1.0;2.0;3.0;4.0;5.0;6.0"
    assert bt.from_port_string("vector list", "1;2;3;4;5;6") == [[1, 2, 3], [4, 5, 6]]
    laban = {"left_upper": None, "right_upper": "forward-low"}
    assert bt.from_port_string("labanotation", bt.to_port_string("labanotation", laban)) == laban
    with pytest.raises(ValueError):
        bt.to_port_string("float", float("nan"))


def test_empty_parameters_are_explained_in_comments():
    xml = bt.to_xml(_model())
    assert "end_position: no right hand found in frames 28-30" in xml


def test_empty_model_is_refused_in_one_line():
    with pytest.raises(ItesError, match="no tasks"):
        bt.to_xml(TaskModel(tasks=[]))


def test_cli_export_bt(tmp_path):
    model_file = _model().write(tmp_path / "model.json")
    out = tmp_path / "tree.xml"
    run = subprocess.run([sys.executable, "-m", "ites_agent.cli", "export", "bt", str(model_file),
                          "-o", str(out)], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert json.loads(run.stdout) == {"tree": str(out), "tasks": ["GRASP", "PTG12", "PTG51"]}
    check_tree(out.read_text(), taskmodel.read(model_file))


def test_cli_export_bt_bad_file_is_one_line(tmp_path):
    bad = tmp_path / "broken.json"
    bad.write_text("{not json")
    run = subprocess.run([sys.executable, "-m", "ites_agent.cli", "export", "bt", str(bad),
                          "-o", str(tmp_path / "t.xml")], capture_output=True, text=True,
                         timeout=120)
    assert run.returncode == 1
    assert run.stderr.strip().startswith("ites: error:") and "broken.json" in run.stderr
    assert len(run.stderr.strip().splitlines()) == 1


@pytest.mark.demos
@pytest.mark.slow
@pytest.mark.parametrize("name", ["place", "shelf", "throw"])
def test_tree_of_each_demo_loads_in_behaviortree_cpp(demos_dir, tmp_path_factory, name):
    from dialogue_support import shared_demos

    model = taskmodel.read(shared_demos(demos_dir, tmp_path_factory).get(name).encoded)
    check_tree(bt.to_xml(model), model)
