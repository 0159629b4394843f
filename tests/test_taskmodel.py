"""The task-model contract: catalogue, JSON round trip, reference files, schema."""

from __future__ import annotations

import copy
import json

import jsonschema
import pytest

from ites_agent import taskmodel as tm
from ites_agent.errors import TaskModelError

DESIGN_EXAMPLE = {
    "version": "2.0",
    "rawdata_path": "demos/place.webm",
    "task_models": [
        {
            "_task": "GRASP",
            "_segment": {"start_frame": 120, "end_frame": 266, "start_s": 4.0, "end_s": 8.87},
            "_verbal_input": "Grasp the spam.",
            "_recognition": {"confidence": 0.97, "engine": "..."},
            "hand_laterality": {"value": "right", "default": "unknown", "type": "string",
                                "description": "the laterality of the manipulating hand",
                                "filled_by_daemon": True},
            "start_position": {"value": [0.1, 0.2, 0.9], "default": [0, 0, 0], "type": "vector",
                               "coordinate_system": "camera", "unit": "m",
                               "description": "the hand position at the start",
                               "filled_by_daemon": True},
        },
        {"_task": "END"},
    ],
}


def test_catalogue_has_the_14_tasks_with_common_parameters():
    assert len(tm.TASK_LABELS) == 14
    for spec in tm.TASKS.values():
        for name in tm.COMMON_PARAMETERS:
            assert name in spec.parameters
    assert "rotation_axis" in tm.TASKS["PTG51"].parameters
    assert "grasp_type" in tm.TASKS["GRASP"].parameters
    assert list(tm.TASKS["STG6"].parameters) == list(tm.COMMON_PARAMETERS)


def test_26_laban_directions_and_12_grasp_types():
    assert len(tm.LABAN_DIRECTIONS) == 26 and len(set(tm.LABAN_DIRECTIONS)) == 26
    assert len(tm.GRASP_TYPES) == 12


def test_schema_validates_design_example():
    jsonschema.Draft202012Validator.check_schema(tm.json_schema())
    jsonschema.validate(DESIGN_EXAMPLE, tm.json_schema())


def test_schema_rejects_unknown_task():
    bad = copy.deepcopy(DESIGN_EXAMPLE)
    bad["task_models"][0]["_task"] = "JUGGLE"
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, tm.json_schema())


def test_schema_rejects_malformed_vector():
    bad = copy.deepcopy(DESIGN_EXAMPLE)
    bad["task_models"][0]["start_position"]["value"] = [0.1, "x"]
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, tm.json_schema())


def test_reader_errors_name_task_and_field():
    bad = copy.deepcopy(DESIGN_EXAMPLE)
    bad["task_models"][0]["start_position"]["value"] = [1, 2]
    with pytest.raises(TaskModelError, match=r"task 1 \(GRASP\): start_position: value must be a vector"):
        tm.from_json(bad)
    bad["task_models"][0]["_task"] = "JUGGLE"
    with pytest.raises(TaskModelError, match="task 1: unknown task 'JUGGLE'"):
        tm.from_json(bad)


def test_round_trip_is_byte_identical(tmp_path):
    model = tm.from_json(DESIGN_EXAMPLE)
    first = tmp_path / "a.json"
    model.write(first)
    again = tm.read(first)
    second = tmp_path / "b.json"
    again.write(second)
    assert first.read_bytes() == second.read_bytes()
    assert again.tasks[0].segment.end_frame == 266
    jsonschema.validate(json.loads(first.read_text()), tm.json_schema())


def test_new_task_fills_template_with_nulls_and_validates(tmp_path):
    task = tm.new_task("PTG51", verbal_input="open the fridge")
    assert set(task.parameters) == set(tm.TASKS["PTG51"].parameters)
    assert all(p.value is None for p in task.parameters.values())
    model = tm.TaskModel(rawdata_path="x.webm", tasks=[task])
    out = model.write(tmp_path / "m.json")
    data = json.loads(out.read_text())
    assert data["task_models"][-1] == {"_task": "END"}
    jsonschema.validate(data, tm.json_schema())


def test_reads_reference_task_file_with_demostration_spelling():
    reference_task = {
        "_task": "GRASP",
        "hand_laterality": {"value": None, "default": "unknown", "type": "string",
                            "description": "laterality", "filled_by_daemon": False,
                            "source": "demostration"},
        "grasp_type": {"value": None, "type": "string", "source": "demostration",
                       "filled_by_daemon": False},
    }
    model = tm.from_json(reference_task)
    assert model.tasks[0].parameters["hand_laterality"].source == "demonstration"
    assert '"demonstration"' in model.dumps() and "demostration" not in model.dumps()
    # a bare list of tasks, as the reference's compiler wrote, reads too
    assert len(tm.from_json([reference_task, {"_task": "END"}]).tasks) == 1


def test_laban_value_is_checked():
    task = tm.new_task("STG6")
    task.parameters["start_laban"].value = {"left_upper": "forward-low", "right_lower": "place-low"}
    tm.TaskModel(tasks=[task]).validate_model()
    task.parameters["start_laban"].value = {"left_upper": "sideways"}
    with pytest.raises(TaskModelError, match="start_laban"):
        tm.TaskModel(tasks=[task]).validate_model()


def test_how_a_laban_value_was_obtained_is_checked():
    """The Labanotation daemon's extra fields (frame, pose, estimated) are in the schema."""
    task = tm.new_task("STG6")
    param = task.parameters["start_laban"]
    param.value = {"left_upper": "forward-low", "right_lower": "place-low"}
    for key, value in {"frame": 12, "pose": "region search",
                       "estimated": {"left_upper": "the shoulder is out of view"}}.items():
        setattr(param, key, value)
    written = tm.TaskModel(tasks=[task]).to_json()
    assert written["task_models"][0]["start_laban"]["estimated"] == {
        "left_upper": "the shoulder is out of view"}
    jsonschema.validate(written, tm.json_schema())
    for key, wrong in {"frame": -1, "pose": "guessed", "estimated": {"left_upper": 3}}.items():
        bad = copy.deepcopy(written)
        bad["task_models"][0]["start_laban"][key] = wrong
        with pytest.raises(jsonschema.ValidationError):
            jsonschema.validate(bad, tm.json_schema())


def test_a_trajectorys_frame_lists_are_checked():
    """Where a path's points come from (found, filled in where the picture was still,
    rejected, missing) is in the schema: lists of frame numbers."""
    task = tm.new_task("PTG12")
    param = task.parameters["hand_trajectory"]
    param.value = [[0.0, 0.0, 0.5], [0.1, 0.0, 0.5], [0.2, 0.0, 0.5]]
    for name in tm.FRAME_LISTS:
        setattr(param, name, [3, 8])
    written = tm.TaskModel(tasks=[task]).to_json()
    jsonschema.validate(written, tm.json_schema())
    for wrong in ([-1], ["8"], 8):
        bad = copy.deepcopy(written)
        bad["task_models"][0]["hand_trajectory"]["interpolated_frames"] = wrong
        with pytest.raises(jsonschema.ValidationError):
            jsonschema.validate(bad, tm.json_schema())


def test_published_schema_file_matches_code():
    assert json.loads(tm.SCHEMA_FILE.read_text()) == tm.json_schema()


def test_bad_file_errors_name_the_file(tmp_path):
    f = tmp_path / "broken.json"
    f.write_text("{not json")
    with pytest.raises(TaskModelError, match="broken.json: not valid JSON"):
        tm.read(f)
    with pytest.raises(TaskModelError, match="missing.json: file not found"):
        tm.read(tmp_path / "missing.json")
