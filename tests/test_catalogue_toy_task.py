"""Adding a task class is one catalogue entry, its corpus file and a retrain.

A toy task, PTG99 "pushing", is added to a copy of the catalogue (`ITES_CATALOGUE`) with one
skill parameter of its own that reuses the extraction PTG11's detach_direction needs; its
corpus file goes into a copy of models/corpus, and the recognizer is retrained into that copy.
In a process of its own (the catalogue is read at import), the toy task must then be
recognized, alone and in a grasp-manipulation-release sequence, be in the recognizers' phrase
list and the task model, and (on the real place demonstration) have its parameter extracted
with the same value as the built-in parameter that names the same extraction.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from ites_agent.catalogue import CATALOGUE_FILE
from ites_agent.config import PROJECT_ROOT

TOY_ENTRY = '''
[tasks.PTG99]
name = "pushing"
spoken_name = "pushing"
words = ["push", "shove"]
phrases = ["push", "shove"]
role = "manipulation"
after = { GRASP = 2.0 }

[tasks.PTG99.parameters.push_direction]
kind = "direction"
description = "direction the hand pushes the object in"
extraction = "direction_at_start"
'''

TOY_CORPUS = [
    "Push the box.", "Push the box forward.", "Push the cup away.", "Push it.",
    "Now push the tray to the back.", "Shove the crate.", "Shove it over there.",
    "Push the bottle a little.", "Push the drawer handle forward.", "Give the box a push.",
    "Push the spam to the left.", "Push the juice towards the wall.", "Push it gently.",
    "I push the bowl across the table.", "Then I push the can forward.",
    "Shove the bag aside.", "Push the plate away from you.", "Push the lid to the side.",
    "Push the chair in.", "Keep pushing the box.", "push the block", "Push the mug back.",
    "And now push it further.", "Push the carton to the right.",
]

PROBE = r'''
import json, sys
from pathlib import Path
from ites_agent.catalogue import TASKS
from ites_agent.language.sequence import recognize_sequence
from ites_agent.language.tasks import TaskRecognizer, train
from ites_agent.speech.vocabulary import TASK_PHRASES
from ites_agent.taskmodel import new_task

corpus, model, video = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3]
train(corpus, model)
rec = TaskRecognizer.load(model)
alone = [rec.recognize(t).task for t in ["Push the box.", "Shove the crate away."]]
seq = recognize_sequence(["Grasp the box.", "Push the box forward.", "Release it."], rec)
out = {
    "alone": alone,
    "sequence": [s.task for s in seq.steps],
    "warnings": [w.message for w in seq.warnings],
    "phrases": "push" in TASK_PHRASES,
    "parameters": list(new_task("PTG99").parameters),
    "label_in_model": "PTG99" in rec.labels,
}
if video:
    from ites_agent.perception import daemons
    findings = daemons.Findings()
    values = {}
    for task, name in (("PTG99", "push_direction"), ("PTG11", "detach_direction")):
        ctx = daemons.SegmentContext(video=Path(video), task=task, start_frame=182,
                                     end_frame=320, fps=30.0, frame_size=(640, 360))
        values[task] = daemons.extract_skill_parameters(ctx, findings=findings)[name].value
    out["extracted"] = values
print(json.dumps(out))
'''


@pytest.mark.slow
def test_a_toy_task_is_one_catalogue_entry_a_corpus_file_and_a_retrain(tmp_path):
    catalogue = tmp_path / "catalogue.toml"
    catalogue.write_text(CATALOGUE_FILE.read_text(encoding="utf-8") + TOY_ENTRY, encoding="utf-8")
    models = tmp_path / "models"
    shutil.copytree(PROJECT_ROOT / "models" / "corpus", models / "corpus")
    with open(models / "corpus" / "PTG99.jsonl", "w", encoding="utf-8") as f:
        for text in TOY_CORPUS:
            f.write(json.dumps({"text": text, "task": "PTG99"}) + "\n")
    demos = Path(os.environ.get("ITES_DEMOS_DIR", PROJECT_ROOT.parent / "shared/data/demos"))
    video = demos / "place.webm"
    env = {**os.environ, "ITES_CATALOGUE": str(catalogue), "HF_HUB_OFFLINE": "1"}
    proc = subprocess.run(
        [sys.executable, "-c", PROBE, str(models / "corpus"), str(models / "toy.npz"),
         str(video) if video.is_file() else ""],
        capture_output=True, text=True, env=env, timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["label_in_model"]
    assert out["alone"] == ["PTG99", "PTG99"]
    assert out["sequence"] == ["GRASP", "PTG99", "RELEASE"] and out["warnings"] == []
    assert out["phrases"]
    assert out["parameters"][-1] == "push_direction"
    if "extracted" in out:  # the real demonstration is there: the parameter is found
        push, detach = out["extracted"]["PTG99"], out["extracted"]["PTG11"]
        assert push is not None and len(push) == 3
        assert abs(sum(x * x for x in push) - 1.0) < 1e-3  # a unit direction
        assert push == detach  # the same extraction as PTG11's detach_direction
