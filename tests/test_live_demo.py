"""`ites demo`: the bundled sample rehearsed live and headless; the conversation is printed, a
scripted user corrects one step, and the task table ends with one line for what the sample
cannot give."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from ites_agent import taskmodel
from ites_agent.sample import LABELS, demo_lines, demo_replies
from ites_agent.session import SegmentRecord
from ites_agent.taskmodel import SkillParameter, Task, TaskModel


def test_demo_lines_say_once_what_every_step_misses():
    def task(label: str, empty: list[str]) -> Task:
        params = {n: SkillParameter(value=None, type="vector", reason=f"no hand for {n}")
                  for n in empty}
        params["hand_laterality"] = SkillParameter(value="right", type="string")
        return Task(task=label, verbal_input=f"do {label}", parameters=params)

    model = TaskModel(tasks=[task("GRASP", ["start_position", "end_laban"]),
                             task("RELEASE", ["end_laban"])])
    lines = demo_lines(model)
    assert len(lines) == 3 and lines[0].startswith(" 1") and "-> GRASP" in lines[0]
    assert "empty" not in lines[0] and "no hand" not in lines[0]
    assert lines[2].startswith("not in the sample")
    assert "end_laban (" not in lines[2] and "end_laban" in lines[2]  # in every step: no count
    assert "start_position (1/2)" in lines[2]


def test_the_demo_user_corrects_the_step_by_the_number_it_was_given():
    segments = [SegmentRecord(index=i, start_frame=0, end_frame=1, start_s=0, end_s=0.1,
                              transcript=t)
                for i, t in ((1, None), (2, "Grasp the red cup."),
                             (3, "Bring the cup over the tray."))]
    assert demo_replies(segments) == [{"say": "The text of 3 is bring the cup to the tray."},
                                      {"say": "yes", "repeat": True}]
    assert demo_replies(segments[:2]) == [{"say": "yes", "repeat": True}]


@pytest.mark.slow
def test_ites_demo_prints_the_conversation_and_the_task_table(tmp_path):
    env = {**os.environ, "ITES_TTS__ENGINE": "none", "HF_HUB_OFFLINE": "1"}
    run = subprocess.run([sys.executable, "-m", "ites_agent.cli", "demo", "-o",
                          str(tmp_path / "demo")],
                         capture_output=True, text=True, env=env, timeout=900)
    assert run.returncode == 0, run.stderr[-2000:]
    err = run.stderr.splitlines()
    said = [line for line in err if line.startswith(("agent: ", "user : "))]
    assert said[0].startswith("agent: ") and any(line.startswith("user : ") for line in said)
    fixed = [line for line in said if line.endswith("is bring the cup to the tray.")]
    assert len(fixed) == 1 and fixed[0].startswith("user : The text of ")
    assert any("Bring the cup to the tray" in line for line in said if line.startswith("agent"))
    missing = [line for line in err if line.startswith("not in the sample")]
    assert len(missing) == 1 and not any("empty:" in line for line in err)
    path = run.stdout.strip().splitlines()[-1]
    model = taskmodel.read(path)
    assert [t.task for t in model.tasks] == list(LABELS)
    assert any(p.reason for t in model.tasks for p in t.parameters.values() if p.value is None)
