"""The one adapter between the dialogue and the pipeline: runs the jobs the manager asks for.

Why an adapter: the manager only says `Run("stage1")`, `Run("recognize")` or `Emit(path)`;
the Textual app runs this in a worker thread and the scripted runner inline, and both get the
same `JobDone` back. The settings are the caller's (the command's), never a process global.
The pipeline is imported by the first job, so importing the dialogue (and opening the app)
does not wait for it.
"""

from __future__ import annotations

import gc
import re
from pathlib import Path

from ites_agent.config import Settings
from ites_agent.dialogue.actions import Action, Emit, Run
from ites_agent.dialogue.events import JobDone
from ites_agent.errors import ItesError
from ites_agent.language.intents import intent_parser
from ites_agent.language.sequence import recognize_sequence
from ites_agent.session import Session

_STEP = re.compile(r"\bstep (\d+)\b")
_REPEATED = re.compile(r"^(segment \d+): \1\b")


def number_warnings(session: Session, warnings: list[str]) -> list[str]:
    """Sequence warnings name steps by position among the kept segments ("step 2: ..."); the
    user sees segment numbers, so say "segment N" with the number shown on screen."""
    kept = session.kept_segments()

    def renumber(match: re.Match[str]) -> str:
        pos = int(match.group(1))
        return f"segment {kept[pos - 1].index}" if 0 < pos <= len(kept) else match.group(0)

    return [_REPEATED.sub(r"\1", _STEP.sub(renumber, w)) for w in warnings]


def warm_up(settings: Settings) -> None:
    """Load the task recognizer and the reply parser before the first question needs them
    (about 4 s on this machine), so answers come back at once.

    Then the objects loaded so far are moved out of the garbage collector's sight
    (`gc.freeze`): the models are hundreds of thousands of objects that live as long as the
    process, and a full collection walking them all paused the screen for 40-140 ms now and
    then, the slowest answers of `benchmarks/dialogue.py`.
    """
    from ites_agent import pipeline  # deferred: as in run_job

    intent_parser(settings)("yes")
    recognize_sequence(["Grasp the cup."], recognizer=pipeline.task_recognizer(settings))
    gc.collect()
    gc.freeze()


def run_job(action: Action, session: Session, settings: Settings, progress=None) -> JobDone:
    """Do the work of a `Run` or `Emit` action; failures come back as `JobDone(error=...)`."""
    # deferred: the pipeline's stages (~0.12 s of imports) load with the first job, in the
    # app's worker thread, not before the app's first screen (benchmarks/startup.py)
    from ites_agent import pipeline

    if isinstance(action, Run):
        name = action.job
    elif isinstance(action, Emit):
        name = "stage2"
    else:
        raise TypeError(f"not a job: {action!r}")
    try:
        if name == "stage1":
            pipeline.run_stage1(session, settings, progress=progress)
            return JobDone(job=name, warnings=tuple(session.state.warnings))
        if name == "recognize":
            warnings = pipeline.recognize_tasks(session, settings)
            return JobDone(job=name, warnings=tuple(number_warnings(session, warnings)))
        assert isinstance(action, Emit)
        path = pipeline.run_stage2(session, settings, output=action.path, progress=progress)
        warnings = session.state.extra.get("sequence_warnings", [])
        return JobDone(job=name, path=Path(path),
                       warnings=tuple(number_warnings(session, list(warnings))))
    except ItesError as exc:
        return JobDone(job=name, error=str(exc))
