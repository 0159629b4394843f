"""Stage 2's perception started in the background during stage 1, one session at a time.

Why: the hands and poses at the segments' frames do not depend on what was said, and whisper
leaves part of the two cores idle (its beam search runs mostly on one), so finding them while
the speech is transcribed (on `perception.workers` threads) takes the larger part of stage 2
off the wall clock.
"""

from __future__ import annotations

import atexit
import logging
import threading
from pathlib import Path

from ites_agent.config import Settings
from ites_agent.perception import daemons
from ites_agent.pipeline.inputs import hand_detector, session_intrinsics, session_motion
from ites_agent.session import Session

log = logging.getLogger(__name__)


class Prefetch:
    """The perception of one session's segments, found on a background thread.

    A plain daemon thread (and the daemon threads of `daemons.find_hands`) with a stop flag,
    joined at exit, so a process that ends early (an error in stage 1, the app quitting)
    neither waits for it nor kills it inside MediaPipe.
    """

    def __init__(self, session: Session, settings: Settings) -> None:
        self.findings = daemons.Findings()
        self.error: BaseException | None = None
        self._stop = threading.Event()
        spans = [(s.start_frame, s.end_frame) for s in session.state.segments]
        intr = session_intrinsics(session, settings)
        motion = session_motion(session)

        def run() -> None:
            try:
                daemons.prefetch_findings(
                    Path(session.state.inputs.video), spans, float(session.state.fps),
                    tuple(session.state.frame_size), intr, self.findings, self._stop.is_set,
                    settings=settings.perception, detector=hand_detector(settings),
                    motion=motion,
                )
            except Exception as exc:  # noqa: BLE001 - stage 2 redoes the work and reports
                self.error = exc

        self._thread = threading.Thread(target=run, name="ites-prefetch", daemon=True)
        self._thread.start()

    def result(self) -> daemons.Findings:
        """The findings, once the background work is done (partial if it failed)."""
        self._thread.join()
        if self.error is not None:
            log.warning("perception ahead of stage 2 failed (%s); stage 2 looks again",
                        self.error)
        return self.findings

    def stop(self, timeout: float | None = 5.0) -> None:
        """Ask the thread to stop between frames and wait for it (at most `timeout` s; None:
        until it stopped)."""
        self._stop.set()
        self._thread.join(timeout)


class Prefetches:
    """The running prefetch, by session folder; stops every one it holds at interpreter exit.

    One session's at a time: starting another stops (abandons) the one before.
    """

    def __init__(self) -> None:
        self._jobs: dict[Path, Prefetch] = {}
        atexit.register(self.stop_all)

    def start(self, session: Session, settings: Settings) -> None:
        """Start the session's prefetch, when the settings ask for one and it has segments."""
        if not settings.perception.prefetch or not session.state.segments:
            return
        self.stop_all()
        self._jobs[session.root.resolve()] = Prefetch(session, settings)

    def take(self, session: Session) -> daemons.Findings:
        """The session's findings from `start` (empty when none ran), once it has finished.

        Why wait rather than stop it: it finds the hands frame by frame on every core
        (`daemons.find_hands`), which is what stage 2 would do next with the same frames; and
        since a frame's hands and pose depend on that frame and its video only, the answers
        are the same whichever thread finds them.
        """
        job = self._jobs.pop(session.root.resolve(), None)
        if job is None:
            return daemons.Findings()
        return job.result()

    def stop_all(self) -> None:
        """Stop every prefetch held (a new session's start, the interpreter's exit)."""
        for key in list(self._jobs):
            self._jobs.pop(key).stop()


#: The process's one registry: stage 1 starts, stage 2 takes.
PREFETCHES = Prefetches()
