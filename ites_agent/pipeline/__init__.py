"""The spine the dialogue drives: stage 1 and stage 2 as plain functions over a session.

Stage 1 (before the user is asked): stops and segments, each segment's instruction clip,
transcripts, and proposals for review. Stage 2: tasks recognized in sequence, skill parameters
extracted per task, the task model written. The rooms:

- `inputs`: checking the files, opening the session, the intrinsics and depth readers;
- `stage1`: segmenting, transcribing (two passes and the re-hearing of out-of-sequence steps);
- `proposals`: the review proposals (ignore, merge, split);
- `prefetch`: stage 2's perception started in the background during stage 1;
- `stage2`: tasks in sequence, skill parameters, the task model;
- `summary`: the lines a person reads;
- `encode`: the whole encode path (stage 1, review, stage 2) `ites encode` and `ites batch` call.

The rules the stages apply live where they belong: the scene's object in
`language.scene`, sentence tests in `language.utterances`, the grasp-manipulation-release
operations in `language.sequence`, inherited parameters in `taskmodel`, the stop inside a
segment in `perception.stops`, hearing a clip in variants in `speech.rehearing`.
"""

from __future__ import annotations

from ites_agent.language.scene import scene_objects
from ites_agent.pipeline.encode import encode_recording
from ites_agent.pipeline.inputs import (
    AUDIO_RATE,
    Progress,
    default_session_dir,
    load_depth,
    load_intrinsics,
    open_or_create_session,
    task_recognizer,
)
from ites_agent.pipeline.proposals import plan_split, propose
from ites_agent.pipeline.stage1 import (
    rehear_out_of_sequence,
    run_stage1,
    segment_session,
    transcribe_session,
)
from ites_agent.pipeline.stage2 import build_task_model, recognize_tasks, run_stage2
from ites_agent.pipeline.summary import summary_lines

#: The name `dialogue.jobs` calls today (kept so that driver keeps working unchanged).
_task_recognizer = task_recognizer

__all__ = [
    "AUDIO_RATE",
    "Progress",
    "build_task_model",
    "default_session_dir",
    "encode_recording",
    "load_depth",
    "load_intrinsics",
    "open_or_create_session",
    "plan_split",
    "propose",
    "recognize_tasks",
    "rehear_out_of_sequence",
    "run_stage1",
    "run_stage2",
    "scene_objects",
    "segment_session",
    "summary_lines",
    "task_recognizer",
    "transcribe_session",
]
