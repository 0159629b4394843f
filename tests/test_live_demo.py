"""`ites demo`: the bundled sample rehearsed live and headless; the conversation is printed, a
scripted user corrects one step, and the task table ends with one line for what the sample
cannot give."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from ites_agent import taskmodel
from ites_agent.sample import LABELS, demo_lines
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


@pytest.mark.slow
def test_ites_demo_prints_the_conversation_and_the_task_table(tmp_path):
    env = {**os.environ, "ITES_TTS__ENGINE": "none", "HF_HUB_OFFLINE": "1"}
    run = subprocess.run([sys.executable, "-m", "ites_agent.cli", "demo", "-o",
                          str(tmp_path / "demo"), "--speed", "3"],
                         capture_output=True, text=True, env=env, timeout=900)
    assert run.returncode == 0, run.stderr[-2000:]
    err = run.stderr.splitlines()
    said = [line for line in err if line.startswith(("agent: ", "user : "))]
    assert said[0].startswith("agent: ") and any(line.startswith("user : ") for line in said)
    assert "user : The text of five is bring the cup to the tray." in said
    assert any("Bring the cup to the tray" in line for line in said if line.startswith("agent"))
    missing = [line for line in err if line.startswith("not in the sample")]
    assert len(missing) == 1 and not any("empty:" in line for line in err)
    path = run.stdout.strip().splitlines()[-1]
    model = taskmodel.read(path)
    assert [t.task for t in model.tasks] == list(LABELS)
    assert any(p.reason for t in model.tasks for p in t.parameters.values() if p.value is None)
