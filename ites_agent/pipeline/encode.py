"""A recording encoded from start to end: stage 1, the review, stage 2.

Why one function: `ites encode` (asking at the terminal or accepting with --yes), `ites demo`
and `ites batch` (many recordings on a pool or a Ray cluster) must encode a recording in
exactly the same way; the review is a parameter (by default every proposal is accepted, as
`--yes` does), and the lines a person reads go to `say`.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from ites_agent import editing, taskmodel
from ites_agent.config import Settings
from ites_agent.pipeline.inputs import Progress, no_progress, open_or_create_session
from ites_agent.pipeline.stage1 import run_stage1, start_early_work
from ites_agent.pipeline.stage2 import run_stage2
from ites_agent.pipeline.summary import summary_lines
from ites_agent.session import Session

#: review(session) -> one line per change made (editing.accept_proposals is `--yes`).
Review = Callable[[Session], list[str]]


def _silent(line: str) -> None:
    return None


def encode_recording(
    video: Path | None = None,
    audio: Path | None = None,
    depth: Path | None = None,
    intrinsics: Path | None = None,
    *,
    output: Path | None = None,
    session_dir: Path | None = None,
    resume: Path | None = None,
    settings: Settings,
    progress: Progress | None = None,
    review: Review = editing.accept_proposals,
    say: Callable[[str], None] = _silent,
) -> tuple[Path, Session]:
    """Encode a recording (or continue session `resume`); returns the task model's path and
    the session. `say` gets the session folder, the review's changes, the sequence warnings
    and one summary line per step."""
    progress = progress or no_progress
    early = None
    heard = Path(audio if audio is not None else video) if video is not None else None
    if resume is None and heard is not None and heard.is_file():
        # whisper and MediaPipe load while the inputs are checked (one core's work); a bad
        # input's error is raised below all the same
        early = start_early_work(heard, settings)
    session = open_or_create_session(video, audio, depth, intrinsics, session_dir=session_dir,
                                     resume=resume, settings=settings)
    say(f"ites: session {session.root}")
    run_stage1(session, settings, progress, early)
    if not session.reached("reviewed"):
        for line in review(session):
            say(f"ites: {line}")
        session.advance("reviewed")
    path = run_stage2(session, settings, output, progress)
    for warning in session.state.extra.get("sequence_warnings", []):
        say(f"ites: warning: {warning}")
    for line in summary_lines(session, taskmodel.read(path)):
        say(line)
    return path, session
