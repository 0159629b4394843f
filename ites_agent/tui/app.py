"""The ITES Textual app: the teaching, review and task screens around one dialogue manager.

Why this shape (after Posting and Harlequin): the app owns the session and the
`DialogueManager`; screens only show the app's state and turn keys and typed lines into
events (`reply`, `press_command`, `give_command`). Every action the manager answers with is
carried out in `perform`: a `Say` goes to the conversation log (and to the speaker when
voice is on), a `Show` brings a screen forward, and `Run`/`Emit` jobs (stage 1, task
recognition, stage 2) run in `@work(thread=True)` workers that report back with messages, so
the screen never waits on a model. Works in 80x24 and larger, with 256 colours, keys only:
letters on the review and task screens, ctrl+letter keys everywhere (never ctrl+enter).
"""

from __future__ import annotations

import gc
import queue
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from textual import work
from textual.app import App
from textual.binding import Binding
from textual.css.query import NoMatches
from textual.message import Message
from textual.reactive import reactive
from textual.worker import get_current_worker

from ites_agent import media
from ites_agent.config import Settings
from ites_agent.dialogue import jobs
from ites_agent.dialogue.actions import (
    Action,
    Emit,
    Finish,
    Listen,
    NoteInstruction,
    Run,
    Save,
    Say,
    Show,
)
from ites_agent.dialogue.events import (
    CommandGiven,
    Event,
    JobDone,
    KeyPressed,
    Started,
    UtteranceHeard,
)
from ites_agent.dialogue.manager import DialogueManager, Turn, norm
from ites_agent.dialogue.prompts import Prompts, default_file
from ites_agent.drivers.script import DialogueLog
from ites_agent.errors import ItesError, StorageError
from ites_agent.session import Session
from ites_agent.taskmodel import read as read_task_model
from ites_agent.tui.formatting import short_path
from ites_agent.tui.screens.help_screen import HelpScreen
from ites_agent.tui.screens.review_screen import ReviewScreen
from ites_agent.tui.screens.task_screen import TaskScreen
from ites_agent.tui.screens.teach_screen import TeachScreen
from ites_agent.tui.view import AppView, build_view, now_text, taskmodel_path
from ites_agent.tui.widgets.frame_preview import thumbnail
from ites_agent.tui.widgets.key_bar import shown_keys
from ites_agent.tui.widgets.motion_meter import MotionMeter
from ites_agent.voice.events import HeardSpeech, Listening
from ites_agent.voice.hearing import Hearing
from ites_agent.voice.loop import VoiceLoop, make_speaker_or_none
from ites_agent.voice.output import SilentPlayer, make_player

Executor = Callable[..., JobDone]


class JobCancelled(Exception):
    """The app is ending: a job stops at its next progress report (its session stays as saved
    so far, resumable), so quitting does not wait for a whole stage to finish."""


class JobFinished(Message):
    """A pipeline job finished in its worker."""

    def __init__(self, event: JobDone) -> None:
        super().__init__()
        self.event = event


class SessionOpened(Message):
    """The session for a recorded demonstration was created (or failed: `error`)."""

    def __init__(self, session: Session | None, error: str | None = None) -> None:
        super().__init__()
        self.session = session
        self.error = error


class ProgressUpdate(Message):
    """A long job advanced."""

    def __init__(self, stage: str, done: int, total: int) -> None:
        super().__init__()
        self.stage, self.done, self.total = stage, done, total


class FramesLoaded(Message):
    """Preview thumbnails of the segments' first and last frames are ready."""


class Heard(Message):
    """A spoken reply was recognized (or `error` says why not); `listen` is the question it
    answers (a reply to a question answered meanwhile is dropped)."""

    def __init__(self, event: UtteranceHeard | None, error: str | None = None,
                 listen: Listen | None = None) -> None:
        super().__init__()
        self.event = event
        self.error = error
        self.listen = listen


class VoiceState(Message):
    """The voice loop listens, asks again, waits for a key, or has heard something."""

    def __init__(self, state: str) -> None:
        super().__init__()
        self.state = state


class MotionSample(Message):
    """Live teaching: the motion value of the newest frame, for the meter."""

    def __init__(self, value: float) -> None:
        super().__init__()
        self.value = value


def _default_executor(action: Action, session: Session, settings: Settings,
                      progress: Callable[[str, int, int], None] | None = None) -> JobDone:
    return jobs.run_job(action, session, settings, progress=progress)


def _freeze_long_lived() -> None:
    """Once the first screen is drawn, its widgets, styles and the loaded libraries live as
    long as the app: move them out of the garbage collector's sight (`gc.freeze`, as
    `dialogue.jobs.warm_up` does for the models), so a full collection no longer walks them
    between an answer and its redraw (up to 90 ms, measured in `benchmarks/dialogue.py`)."""
    gc.collect()
    gc.freeze()


class _SerialManager:
    """The dialogue manager behind a lock: the live driver's thread and the screen both send
    it events, one at a time."""

    def __init__(self, manager: DialogueManager, lock: threading.RLock) -> None:
        self._manager = manager
        self._lock = lock

    def handle(self, event: Event) -> list[Action]:
        """`DialogueManager.handle`, serialized."""
        with self._lock:
            return self._manager.handle(event)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._manager, name)


VOICE_OFF_SHOWN_S = 10.0
"""How long the reason for no voice replies stays on the screen (a toast); push-to-talk
meanwhile does not show it again."""


class ItesApp(App):
    """Teach, review and encode a demonstration."""

    CSS_PATH = "ites.tcss"
    TITLE = "ITES"
    ENABLE_COMMAND_PALETTE = False
    MODES = {"teach": TeachScreen, "review": ReviewScreen, "tasks": TaskScreen}

    view: reactive[AppView | None] = reactive(None, init=False)
    """What the screens show, derived from the session and the dialogue (`tui.view`) after
    every event; each screen draws it when it changes (`screens.base.ViewScreen`)."""
    BINDINGS = [
        Binding("ctrl+o", "show_view('teach')", "teach"),
        Binding("ctrl+r", "show_view('review')", "review"),
        Binding("ctrl+t", "show_view('tasks')", "tasks"),
        Binding("ctrl+g", "talk", "talk"),
        Binding("ctrl+f", "finish", "finish"),
        Binding("ctrl+q", "quit", "quit"),
        # ctrl+c quits too (Textual's default only tells how to quit): the same shutdown
        Binding("ctrl+c", "quit", "quit", show=False, priority=True),
    ]

    def __init__(
        self,
        session: Session | None = None,
        video: Path | None = None,
        output: Path | None = None,
        settings: Settings | None = None,
        start_view: str = "teach",
        speak: bool = False,
        executor: Executor | None = None,
        parse: Callable[[str], Any] | None = None,
        cursor_blink: bool = True,
        load_frames: bool = True,
        warm: bool = True,
        session_dir: Path | None = None,
        live: bool = False,
        on_instruction: Callable[[str, float | None], None] | None = None,
        live_source: Any = None,
        voice_source: Any = None,
        hands_free: bool = True,
    ) -> None:
        super().__init__()
        self.session = session
        self.video = Path(video) if video else None
        self.output = Path(output) if output else None
        self.settings = settings if settings is not None else Settings()
        """The command's settings (None: the built-in ones and ITES_* variables, no file)."""
        self.start_view = start_view
        self.speak_enabled = speak
        self.executor = executor or _default_executor
        self.parse = parse
        self.cursor_blink = cursor_blink
        self.load_frames = load_frames
        self.warm = warm
        self.session_dir = Path(session_dir) if session_dir else None
        self.live = live or live_source is not None
        self.live_source = live_source
        """An opened `capture` source (camera, Kinect, replay): `drivers.live.LiveTeaching` runs
        the stop-and-go demonstration in a worker, and the review follows in this app."""
        self._teaching: Any = None
        self._manager_lock = threading.RLock()
        self.on_instruction = on_instruction
        """Live teaching: called with each instruction heard (the live driver keeps it with the
        segment it cuts at the next stop)."""
        self.manager: DialogueManager | None = None
        self.prompts = Prompts.load(default_file(self.settings.paths.prompts_dir))
        self.progress: tuple[str, int, int] | None = None
        self.focus_segment: int | None = None
        self.listening: Listen | None = None
        self.status: str = ""
        self.last_latency_s: float | None = None
        self._view = start_view
        self._thumbs: dict[int, np.ndarray] = {}
        self._model_cache: tuple[str, float, Any] | None = None
        self._speaker: Any = None
        self.voice_source = voice_source
        """Where voice replies come from: None for the microphone (`asr.microphone`), or an
        `voice.sources.AudioSource` (a recording, in tests and demos)."""
        self.hands_free = hands_free
        """With voice on, listen after each question without a key (push-to-talk stays)."""
        self.voice_state = ""
        """What the voice loop does now: listening, reasking, waiting, heard, or nothing."""
        self.hearing_status = ""
        """The voice loop's state in words, for the now line ("listening...")."""
        self._voice: Any = None
        self._voice_error: str | None = None
        self._voice_error_shown = 0.0
        """When the reason for no voice replies was last shown (`time.monotonic`)."""
        self._voice_jobs: queue.Queue[tuple[str, Any, int]] = queue.Queue()
        self._voice_running = False
        self._voice_lock = threading.Lock()
        self._microphone: Any = None
        self._log = None
        self._error_status = ""
        """The status line an error of the manager set (cleared by the next event it takes)."""

    # -- start -----------------------------------------------------------------------------

    async def on_mount(self) -> None:
        """Fill in the widgets once they are mounted."""
        await self.switch_mode(self.start_view)
        if self.session is not None:
            self._begin()
        elif self.video is not None:
            self.status = f"opening {self.video.name}..."
            self.open_video(self.video)
        else:
            self.status = "no session"
        self.sync_screen()
        self.call_after_refresh(_freeze_long_lived)

    def on_unmount(self) -> None:
        """The app ends: a live demonstration stops (its thread would hold the process open
        until the camera or the replay ends); what it froze may be garbage now (tests run
        many apps in a process)."""
        if self._teaching is not None:
            self._teaching.finish()
        self.close_voice()
        gc.unfreeze()

    @work(thread=True, exclusive=True, group="open")
    def open_video(self, video: Path) -> None:
        """Check the video and create its session (probing decodes it: a second or two)."""
        # deferred: the pipeline (~0.12 s of imports) loads in this worker, not before the
        # first screen
        from ites_agent.pipeline import open_or_create_session

        try:
            session = open_or_create_session(video=video, session_dir=self.session_dir,
                                             settings=self.settings)
        except ItesError as exc:
            self.post_message(SessionOpened(None, str(exc)))
            return
        self.post_message(SessionOpened(session))

    def on_session_opened(self, message: SessionOpened) -> None:
        """Handle the session opened message."""
        if message.error:
            self.status = message.error
            self.notify(message.error, severity="error", timeout=30)
            self.sync_screen()
            return
        self.session = message.session
        self.status = ""  # "opening FILE..." is over
        self._begin()

    def _begin(self) -> None:
        assert self.session is not None
        self.manager = DialogueManager(self.session, prompts=self.prompts, output=self.output,
                                       parse=self.parse, live=self.live,
                                       settings=self.settings)
        self._log = DialogueLog(self.session.path("dialogue.jsonl"), append=True)
        if self.load_frames:
            self.load_thumbnails()
        if self.warm:
            self.warm_up()
        if self.live_source is not None:
            self.run_live()  # the live driver starts the dialogue from its own thread
        else:
            self.dispatch(Started(live=self.live))

    @work(thread=True, exclusive=True, group="warm")
    def warm_up(self) -> None:
        """Load the language models while the user reads the first question."""
        try:
            jobs.warm_up(self.settings)
        except ItesError as exc:
            self.call_from_thread(self.notify, str(exc), severity="error", timeout=20)
        if not self.is_running:  # the app ended while the models loaded: nothing to freeze for
            gc.unfreeze()

    # -- the dialogue ----------------------------------------------------------------------

    def dispatch(self, event: Event) -> None:
        """Hand one event to the manager and carry out what it answers."""
        if self.manager is None:
            return
        try:
            with self._manager_lock:  # the live driver's thread talks to the manager too
                actions = self.manager.handle(event)
        except ItesError as exc:  # one line, not a crash: a save that failed (disk full,
            # read-only) says "not saved"; any other problem says what it is
            self.status = f"not saved: {exc}" if isinstance(exc, StorageError) else str(exc)
            self._error_status = self.status
            self.notify(str(exc), severity="error", timeout=30)
            self.sync_screen()
            return
        if self._error_status and self.status == self._error_status:
            self.status = ""  # the next event went through: the note is no longer true
        self._error_status = ""
        self.perform(actions)

    # -- live teaching -----------------------------------------------------------------------

    @work(thread=True, exclusive=True, group="live")
    def run_live(self) -> None:
        """The stop-and-go demonstration from the live source; the review follows here."""
        # deferred: the live driver (stop detector, recorder; ~0.12 s of imports) is for live
        # teaching only, and `ites review` should not wait for it before its first screen
        from ites_agent.drivers.live import LiveTeaching

        try:
            speaker = make_speaker_or_none(self.settings) if self.speak_enabled else None
            self._teaching = LiveTeaching(
                self.live_source, self.session, manager=_SerialManager(self.manager,
                                                                      self._manager_lock),
                speaker=speaker, settings=self.settings,
                on_action=lambda action: self._from_live(self._live_action, action),
                on_event=lambda event: self._from_live(self._live_event, event))
            result = self._teaching.run()
        except ItesError as exc:
            self.call_from_thread(self.notify, str(exc), severity="error", timeout=30)
            return
        finally:
            self._teaching = None
        if self.load_frames:  # the live segments' first and last frames, for the review
            self._from_live(lambda _: self.load_thumbnails(), None)
        self._from_live(self.perform, list(result.pending))

    def _from_live(self, method: Callable[[Any], None], arg: Any) -> None:
        """Run `method(arg)` on the UI thread for the live driver's thread, unless the app
        has ended meanwhile (then there is no screen left to show it on)."""
        if self.is_running:
            try:
                self.call_from_thread(method, arg)
            except RuntimeError:  # the app stopped between the check and the call
                pass

    def _live_action(self, action: Action) -> None:
        """What the live driver carried out, shown here (it speaks and listens itself)."""
        if isinstance(action, Show) and action.view != self._view:
            self._view = action.view
            self.switch_mode(action.view)
        if isinstance(action, Listen):
            self.listening = action
        if self._log is not None and self.manager is not None:
            self._log.write_new(self.manager.turns)
        self.sync_screen()

    def _live_event(self, event: Any) -> None:
        """The hand stopped or moves again: the meter says so."""
        kind = type(event).__name__
        if kind in ("StopSeen", "MoveSeen") and isinstance(self.screen, TeachScreen):
            self.screen.query_one(MotionMeter).set_state(
                "still" if kind == "StopSeen" else "moving")

    def check_action(self, action: str, parameters: tuple[object, ...]) -> bool | None:
        """ctrl+f (end the demonstration) exists only while a live demonstration runs."""
        if action == "finish":
            return self._teaching is not None
        return True

    def action_finish(self) -> None:
        """End the live demonstration (ctrl+f) and go on to the review."""
        if self._teaching is not None:
            self._teaching.finish()

    def perform(self, actions: list[Action]) -> None:
        """Carry out the manager's actions, then redraw."""
        for action in actions:
            if isinstance(action, Say):
                if self.speak_enabled:
                    self.say_aloud(action.text)
                if action.key == "help":
                    self.show_help(action.text)
            elif isinstance(action, Show):
                self.focus_segment = action.segment
                if action.view != self._view:
                    self._view = action.view
                    self.switch_mode(action.view)
            elif isinstance(action, Listen):
                self.listening = action
                self.listen_hands_free(action)
            elif isinstance(action, Run | Emit):
                self.progress = ("working", 0, 0)
                self.run_job(action)
            elif isinstance(action, Finish):
                if action.code == 0:
                    self.notify(f"task model written: {short_path(action.path)}", timeout=8)
                else:
                    self.notify("; ".join(action.messages) or "failed", severity="error",
                                timeout=15)
            elif isinstance(action, NoteInstruction):
                if self.on_instruction is not None:
                    self.on_instruction(action.text, action.confidence)
            elif isinstance(action, Save):
                pass  # the session is saved already; the redraw below shows it
        if self._log is not None and self.manager is not None:
            self._log.write_new(self.manager.turns)
        self.sync_screen()

    def reply(self, text: str) -> None:
        """A typed answer (during live teaching "that's all" ends the demonstration)."""
        if not text.strip():
            return
        if self._teaching is not None and self.manager is not None:
            if norm(text) in {norm(f) for f in self.manager.prompts.finish_phrases}:
                self._teaching.finish()
                return
        self.dispatch(UtteranceHeard(text, confidence=1.0, via="typed"))

    def press_command(self, key: str, segment: int | None) -> None:
        """A command key on the review screen, acting on `segment`."""
        self.dispatch(KeyPressed(key, segment))

    def give_command(self, intent: str, **fields: Any) -> None:
        """A command a screen built (inline edit, task picker, save)."""
        self.dispatch(CommandGiven(intent, **fields))

    def feed(self, event: Event) -> None:
        """For live drivers in other threads: deliver an event on the UI thread."""
        self.call_from_thread(self.dispatch, event)

    # -- workers ---------------------------------------------------------------------------

    @work(thread=True, exclusive=True, group="job")
    def run_job(self, action: Action) -> None:
        """Pipeline work off the UI thread; the result comes back as a message."""
        assert self.session is not None
        worker = get_current_worker()

        def progress(stage: str, done: int, total: int) -> None:
            if worker.is_cancelled:
                raise JobCancelled(stage)
            self.post_message(ProgressUpdate(stage, done, total))

        try:
            event = self.executor(action, self.session, self.settings, progress=progress)
        except JobCancelled:
            return
        except ItesError as exc:  # an executor that raises instead of reporting
            job = action.job if isinstance(action, Run) else "stage2"
            event = JobDone(job=job, error=str(exc))
        self.post_message(JobFinished(event))

    def on_job_finished(self, message: JobFinished) -> None:
        """Handle the job finished message."""
        self.progress = None
        self._model_cache = None
        if message.event.job == "stage1":
            self.load_thumbnails()
        self.dispatch(message.event)

    def on_progress_update(self, message: ProgressUpdate) -> None:
        """Handle the progress update message."""
        self.progress = (message.stage, message.done, message.total)
        self.sync_screen()

    @work(thread=True, exclusive=True, group="frames")
    def load_thumbnails(self) -> None:
        """Decode the segments' first and last frames once (one sequential pass)."""
        session = self.session
        if session is None or not session.state.segments or not session.state.inputs.video:
            return
        wanted = sorted({f for s in session.state.segments for f in (s.start_frame, s.end_frame)}
                        - set(self._thumbs))
        if not wanted:
            return
        try:
            frames = media.read_frames(session.state.inputs.video, wanted)
        except ItesError:
            return
        for index, frame in frames.items():
            self._thumbs[index] = thumbnail(frame)
        self.post_message(FramesLoaded())

    def on_frames_loaded(self, message: FramesLoaded) -> None:
        """The pictures are decoded: the review's preview shows them (also under a modal)."""
        for screen in self.screen_stack:
            if isinstance(screen, ReviewScreen):
                screen.update_preview()

    # -- voice: the agent speaks and hears through the one voice loop (ites_agent.voice) ------

    def say_aloud(self, text: str) -> None:
        """Speak `text` with the configured voice, in turn with the other voice jobs."""
        self._voice_job(("say", text, 0))

    def listen_hands_free(self, listen: Listen) -> None:
        """Voice on: after the question the agent listens without a key; after a silence it
        asks once more and listens again, then waits (ctrl+g or typing still answer)."""
        if self.speak_enabled and self.hands_free:
            self._voice_job(("listen", listen, 0))

    def action_talk(self) -> None:
        """Push-to-talk: listen for one reply through the microphone."""
        if self.manager is None or self.listening is None:
            return
        self.voice_state = "listening"
        self.status = "listening..."
        self.sync_screen()
        self.listen_once(self.listening)

    def listen_once(self, listen: Listen) -> None:
        """One spoken reply (push-to-talk): the voice loop hears one turn for `listen`."""
        self._voice_job(("listen", listen, -1))

    def _voice_job(self, job: tuple[str, Any, int]) -> None:
        with self._voice_lock:
            self._voice_jobs.put(job)
            if not self._voice_running:
                self._voice_running = True
                self.voice_worker()

    def _next_voice_job(self) -> tuple[str, Any, int] | None:
        """The next voice job, or None (and the worker ends) when there is none."""
        with self._voice_lock:
            try:
                return self._voice_jobs.get_nowait()
            except queue.Empty:
                self._voice_running = False
                return None

    def close_voice(self) -> None:
        """Close the microphone the voice loop opened (the app ends)."""
        if self._microphone is not None:
            self._microphone.__exit__(None, None, None)
            self._microphone = None

    def _voice_loop(self) -> Any:
        """The voice loop over the microphone (or `voice_source`), built on first use; None
        when there is no microphone (then the agent only speaks, and says so once)."""
        if self._voice is None and self._voice_error is None:
            if self._speaker is None:
                self._speaker = make_speaker_or_none(self.settings) or False
            source = self.voice_source
            try:
                if source is None:
                    # deferred: the microphone and the capture room under it (~0.06 s of
                    # imports) only when voice replies are on, not before the first screen
                    from ites_agent.speech.microphone import Microphone

                    self._microphone = Microphone.from_settings(self.settings).__enter__()
                    source = self._microphone
                player = (make_player(self.settings.tts.output_device)
                          if self._speaker and self.voice_source is None else SilentPlayer())
            except ItesError as exc:
                self._voice_error = f"voice replies off: {exc}"
                self._show_voice_off()
                return None
            self._voice = VoiceLoop(source, Hearing(self.settings, parse=self.parse),
                                    speaker=self._speaker or None, player=player,
                                    settings=self.settings, on_event=self._voice_event)
            self._voice.warm()  # engines load while the first question is said, not after
        return self._voice

    def _show_voice_off(self) -> None:
        """Say why there are no voice replies (from the voice worker's thread)."""
        self._voice_error_shown = time.monotonic()
        self.call_from_thread(self.notify, self._voice_error, severity="warning",
                              timeout=VOICE_OFF_SHOWN_S)

    def _voice_event(self, event: Any) -> None:
        """What the voice loop reports (its thread): the screen says when it listens."""
        if isinstance(event, Listening):
            self.post_message(VoiceState("listening"))
        elif isinstance(event, HeardSpeech):
            self.post_message(VoiceState("heard"))

    @work(thread=True, group="voice")
    def voice_worker(self) -> None:
        """The voice jobs in order (say, listen), one at a time, while there are any."""
        worker = get_current_worker()
        while not worker.is_cancelled:
            job = self._next_voice_job()
            if job is None:
                return
            try:
                self._voice_do(job, worker)
            except ItesError as exc:
                self.speak_enabled = self.speak_enabled and job[0] != "say"
                self.post_message(Heard(None, f"voice: {exc}"))
        with self._voice_lock:
            self._voice_running = False

    def _voice_do(self, job: tuple[str, Any, int], worker: Any) -> None:
        kind, what, attempt = job
        loop = self._voice_loop()
        if kind == "say":
            if loop is None:
                if self._speaker:
                    self._speaker.speak(what)
                return
            barged = loop.say(what)
            if barged is not None:  # the user cut the read-back short with a command
                while not self._voice_jobs.empty():
                    self._voice_jobs.get_nowait()
                self.post_message(Heard(barged, listen=self.listening))
            return
        listen: Listen = what
        if listen is not self.listening:
            return  # answered meanwhile (typed, a key)
        if loop is None:
            if attempt < 0:  # push-to-talk: no longer "listening...", and why
                if time.monotonic() - self._voice_error_shown > VOICE_OFF_SHOWN_S:
                    self._show_voice_off()  # else it is on the screen still
                self.post_message(VoiceState(""))
            return

        def moved_on() -> bool:
            return (worker.is_cancelled or self.listening is not listen
                    or not self._voice_jobs.empty())

        event = loop.hear(listen, stop=moved_on)
        if event is not None and event.text.strip():
            self.post_message(Heard(event, listen=listen))
        elif moved_on():
            self.post_message(VoiceState(""))
        elif attempt == 0:  # hands-free: ask once more, then wait
            self.post_message(VoiceState("reasking"))
            self._voice_jobs.put(("say", listen.question, 0))
            self._voice_jobs.put(("listen", listen, 1))
        else:
            self.post_message(VoiceState("waiting"))

    def on_voice_state(self, message: VoiceState) -> None:
        """Show what the voice loop does now (listening, waiting for a key)."""
        self.voice_state = message.state
        self.status = {"listening": "listening...",
                       "waiting": "I did not hear an answer: press ctrl+g to talk, or type it",
                       }.get(message.state, "")
        self.hearing_status = self.status
        self.sync_screen()

    def on_heard(self, message: Heard) -> None:
        """A spoken reply (or why there is none) from the voice loop."""
        self.status = ""
        self.voice_state = ""
        if message.error:
            self.notify(message.error, severity="warning")
            self.sync_screen()
            return
        assert message.event is not None
        if message.listen is not None and message.listen is not self.listening:
            self.sync_screen()
            return  # the question was answered another way meanwhile
        self.dispatch(message.event)

    def on_motion_sample(self, message: MotionSample) -> None:
        """Handle the motion sample message."""
        if isinstance(self.screen, TeachScreen):
            self.screen.query_one(MotionMeter).push(message.value)

    # -- what screens read -----------------------------------------------------------------

    def sync_screen(self) -> None:
        """Derive the view from the session and the dialogue; the screens follow it."""
        started = time.perf_counter()
        self.view = build_view(self)
        focus = self.focus_segment
        if focus is not None:
            for screen in self.screen_stack:
                if isinstance(screen, ReviewScreen) and screen.is_mounted:
                    try:
                        screen.select(self.take_focus_segment())
                    except NoMatches:  # a screen still composing selects it when mounted
                        self.focus_segment = focus
        self.last_latency_s = time.perf_counter() - started

    refresh_view = sync_screen

    def take_focus_segment(self) -> int | None:
        """The segment the dialogue just talked about (a row to highlight), once."""
        focus, self.focus_segment = self.focus_segment, None
        return focus

    def show_help(self, said: str) -> None:
        """The help as a screen over the one in front (not twice)."""
        if isinstance(self.screen, HelpScreen):
            return
        self.push_screen(HelpScreen(said, shown_keys(self.screen)))

    def action_show_view(self, view: str) -> None:
        """Bring a screen forward (ctrl+o teach, ctrl+r review, ctrl+t tasks)."""
        if view != self._view:
            self._view = view
            self.switch_mode(view)

    def turns(self) -> list[Turn]:
        """The dialogue so far."""
        return self.manager.turns if self.manager else []

    def now_text(self) -> str:
        """What the user should do now: the open question, or what the agent is doing."""
        return now_text(self)[0]

    def thumbnail(self, frame: int) -> np.ndarray | None:
        """The preview picture of `frame`, when loaded."""
        return self._thumbs.get(frame)

    def taskmodel_path(self) -> Path | None:
        """The task model written for this session, if any (a copied session's own)."""
        return taskmodel_path(self.session) if self.session is not None else None

    def task_model(self):
        """The written task model (read once per change of the file), or None."""
        path = self.taskmodel_path()
        if path is None or not path.is_file():
            return None
        stamp = path.stat().st_mtime
        if self._model_cache and self._model_cache[:2] == (str(path), stamp):
            return self._model_cache[2]
        try:
            model = read_task_model(path)
        except ItesError:
            return None
        self._model_cache = (str(path), stamp, model)
        return model

    def warnings(self) -> list[str]:
        """The sequence warnings of the last recognition."""
        return list(self.manager.warnings) if self.manager else []

    def task_name(self, label: str | None) -> str:
        """How a task label reads."""
        return self.prompts.task_name(label)

    def save_question(self) -> str:
        """The confirmation asked before writing the task model."""
        target = self.output or (self.session.path("taskmodel.json") if self.session else "")
        return f"Write the task model to {short_path(target)}?"
