"""The `ites` command: thin argument parsing over the pipeline's functions.

Contract (docs/ARCHITECTURE.md): machine-readable output goes to stdout as JSON, progress and logs
to stderr. A user error prints one line `ites: error: ...` and exits 1 (2 for usage errors and
commands whose engine is not built yet); it never prints a traceback.

The settings are read once, by the callback (`--config`), and passed down from here to every
stage (`_settings(ctx)`); nothing below the command line needs to look them up.

Why the command bodies import their stage inside the function: every stage module pulls in
pydantic, numpy, OpenCV, spaCy or Textual (0.3-2.5 s of imports on this machine), and a
module-top import would make `ites --help` and each command's `--help` pay for all of them
(`benchmarks/startup.py` measures it). Only the standard library, typer and the cheap
`errors`/`native_logs` are imported at the top.
"""

from __future__ import annotations

import asyncio
import contextlib
import datetime as dt
import json
import logging
import os
import signal
import sys
import threading
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Optional

import typer

from ites_agent import __version__
from ites_agent.errors import ItesError
from ites_agent.native_logs import (
    NATIVE_LOG,
    filter_native_stderr,
    is_filter_thread,
    native_logs_to,
    restore_stderr,
)
from ites_agent.private_files import WRITING

if TYPE_CHECKING:
    from ites_agent.config import Settings

app = typer.Typer(
    name="ites",
    help="ITES Agent: teach a robot a manipulation by showing it once and talking it through.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
)

log = logging.getLogger("ites_agent")


class _WordArgument(typer.core.TyperArgument):
    """An argument with a metavar shows only that in --help (typer 0.29 appends the Python
    annotation, `TEXT... <list[str]>`, which tells a user nothing)."""

    def display_type_rich(self, ctx) -> str | None:
        return None if self.metavar else super().display_type_rich(ctx)


class _WordsHelp(typer.core.TyperCommand):
    """A command whose named arguments read as words in --help (see `_WordArgument`)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        for param in self.params:
            if type(param) is typer.core.TyperArgument:
                param.__class__ = _WordArgument


def _emit(obj: object) -> None:
    """One JSON document (one line) on stdout."""
    sys.stdout.write(json.dumps(obj, ensure_ascii=False) + "\n")
    sys.stdout.flush()


def _settings(ctx: typer.Context) -> Settings:
    """The settings `main_options` read (subcommands of `export` inherit them)."""
    return ctx.find_root().obj


def _version(value: bool) -> None:
    if value:
        typer.echo(f"ites {__version__}")
        raise typer.Exit()


@app.callback()
def main_options(
    ctx: typer.Context,
    config: Annotated[
        Optional[Path], typer.Option("--config", help="Settings file (TOML).", metavar="FILE")
    ] = None,
    verbose: Annotated[int, typer.Option("--verbose", "-v", count=True, help="More log.")] = 0,
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Print version.")
    ] = False,
) -> None:
    """Read the settings once, before any command runs; the commands pass them down."""
    # deferred: pydantic-settings costs ~0.3 s, which `ites --help` does not need
    from ites_agent.config import install_redaction, load_settings

    settings = load_settings(config)
    ctx.obj = settings
    level = logging.DEBUG if verbose > 1 else logging.INFO if verbose else settings.log_level
    logging.basicConfig(level=level, stream=sys.stderr, format="ites: %(levelname)s: %(message)s")
    install_redaction(settings)


# ---------------------------------------------------------------------------------------------
# the whole job


@app.command()
def demo(
    ctx: typer.Context,
    output_dir: Annotated[
        Optional[Path], typer.Option("--out", "-o", help="Folder for the demo's session.")
    ] = None,
    speed: Annotated[float, typer.Option(help="Play the sample X times as fast.",
                                         metavar="X")] = 2.0,
) -> None:
    """Rehearse live teaching offline on a bundled sample: the conversation, then the tasks.

    The sample is replayed as a live camera and microphone; its own voice says each step, a
    scripted user corrects one and says yes to the rest. Prints the task model's path."""
    # deferred: the live drivers pull numpy, OpenCV, whisper's and the voice's libraries
    from ites_agent import taskmodel
    from ites_agent.capture import open_source_or_fail
    from ites_agent.drivers.rehearsal import rehearse
    from ites_agent.drivers.script import Reply
    from ites_agent.sample import demo_lines, demo_replies, ensure_sample
    from ites_agent.session import Session

    settings = _settings(ctx)
    typer.echo("ites: rendering the sample demonstration (first run only)...", err=True)
    video = ensure_sample(settings)
    stamp = dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    root = output_dir or settings.paths.sessions_dir / f"demo-{stamp}"
    # lossless: on a busy machine the sample waits rather than losing frames (and steps)
    source = open_source_or_fail(f"replay:{video}", settings, speed=speed, lossless=True)
    session = Session.create(root)
    typer.echo(f"ites: session {session.root}; the sample plays as a live camera "
               f"({speed:g}x)", err=True)
    try:
        result = rehearse(source, session, [], output=session.path("taskmodel.json"),
                          settings=settings, show=_conversation_line,
                          review_replies=lambda s: [Reply(**r) for r in
                                                    demo_replies(s.state.segments)])
    finally:
        source.close()
    if result.review.taskmodel is None:
        _script_exit(result.review, session)
    for line in demo_lines(taskmodel.read(result.review.taskmodel)):
        typer.echo(line, err=True)
    typer.echo(str(result.review.taskmodel))


@app.command()
def encode(
    ctx: typer.Context,
    video: Annotated[Optional[Path], typer.Argument(help="The demonstration video.")] = None,
    audio: Annotated[Optional[Path], typer.Option(help="Separate audio (WAV, any rate).")] = None,
    depth: Annotated[Optional[Path], typer.Option(help="Depth frames (.npy, millimetres).")] = None,
    intrinsics: Annotated[Optional[Path], typer.Option(help="Camera intrinsics (JSON).")] = None,
    yes: Annotated[bool, typer.Option("--yes", "-y", help="Accept every proposal.")] = False,
    output: Annotated[Optional[Path], typer.Option("--output", "-o", help="Task model file.")] = None,
    session: Annotated[Optional[Path], typer.Option(help="Session folder to create.")] = None,
    resume: Annotated[Optional[Path], typer.Option(help="Continue this session folder.")] = None,
) -> None:
    """Encode a recorded demonstration into a task model (batch, no app)."""
    with _interrupt_leaves_at_once("its session keeps what is done: ites encode --resume "
                                   "SESSION goes on"):
        path, root = _encode(_settings(ctx), video, audio, depth, intrinsics, yes, output,
                             session, resume)
    _emit({"taskmodel": str(path), "session": str(root)})


@contextlib.contextmanager
def _interrupt_leaves_at_once(hint: str):
    """While the block runs, ctrl+c says so (with `hint`) and ends the process at once when
    worker threads are at work (the early hearing inside whisper, a decoder): a
    KeyboardInterrupt unwinding the main thread would free their models under them, and the
    process would end in a native abort or a segmentation fault instead of the line. With no
    such thread it is the usual KeyboardInterrupt."""

    def interrupted(signum, frame) -> None:
        for bar in _BARS:  # a progress bar left drawn would stand on the line after the exit
            with contextlib.suppress(Exception):
                bar.stop()
        if _busy():
            sys.stderr.write(f"\nites: interrupted; {hint}\n")
            _leave_at_once_if_busy(130)
        raise KeyboardInterrupt

    before = signal.signal(signal.SIGINT, interrupted)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, before)


_BARS: list = []
"""The progress bars drawn on this terminal (`_progress_printer`), for ctrl+c to take away."""


def _progress_printer():
    """A progress callback for stderr: a bar on a terminal, a line per step otherwise."""
    if sys.stderr.isatty():
        from rich.progress import Progress  # deferred: rich costs ~0.2 s, only for a terminal

        bar = Progress(transient=True, console=None)
        _BARS.append(bar)
        tasks: dict[str, int] = {}

        def show(stage: str, done: int, total: int) -> None:
            if stage not in tasks:
                if not bar.live.is_started:
                    bar.start()
                tasks[stage] = bar.add_task(stage, total=total or 1)
            bar.update(tasks[stage], completed=done, total=total or 1)
            if all(bar.tasks[i].finished for i in tasks.values()):
                bar.stop()

        return show

    def line(stage: str, done: int, total: int) -> None:
        if done == total or done == 0:
            sys.stderr.write(f"ites: {stage} {done}/{total}\n")

    return line


def _encode(settings: Settings, video, audio, depth, intrinsics, yes, output, session_dir,
            resume) -> tuple[Path, Path]:
    """Stage 1, review (proposals accepted or asked), stage 2; summary on stderr."""
    # deferred: the pipeline pulls numpy, OpenCV, MediaPipe, whisper and spaCy
    from ites_agent import editing
    from ites_agent.pipeline.encode import encode_recording
    from ites_agent.terminal_review import review_proposals

    path, session = encode_recording(
        video, audio, depth, intrinsics, output=output, session_dir=session_dir,
        resume=resume, settings=settings, progress=_progress_printer(),
        review=editing.accept_proposals if yes else review_proposals,
        say=lambda line: typer.echo(line, err=True),
    )
    return path, session.root


# ---------------------------------------------------------------------------------------------
# stages on their own


@app.command()
def segment(
    ctx: typer.Context,
    video: Annotated[Path, typer.Argument(help="The demonstration video.")],
    as_json: Annotated[bool, typer.Option("--json", help="Print the segments as JSON.")] = False,
    plot: Annotated[Optional[Path], typer.Option(help="Write a picture of the signal (PNG).")] = None,
) -> None:
    """Find the hand's stops and cut the demonstration into segments."""
    # deferred: stop finding pulls numpy, OpenCV and silero-vad's ONNX Runtime
    from ites_agent.perception.segmentation import segment_video

    result = segment_video(video, settings=_settings(ctx).segmentation)
    if plot is not None:
        from ites_agent.perception.plot import plot_segmentation  # deferred: matplotlib

        plot_segmentation(result, plot, title=f"{video.name}: {len(result.segments)} segments")
        typer.echo(f"ites: plot written to {plot}", err=True)
    if as_json:
        _emit(result.to_json())
    else:
        for seg in result.segments:
            typer.echo(
                f"segment {seg.index + 1}: frames {seg.start_frame}-{seg.end_frame} "
                f"({seg.start_s:.2f}-{seg.end_s:.2f} s), instruction in frames "
                f"{seg.pause[0]}-{seg.pause[1]}"
            )


@app.command()
def transcribe(
    ctx: typer.Context,
    media: Annotated[Path, typer.Argument(help="A WAV file or a video with audio.")],
    start: Annotated[Optional[float], typer.Option(help="Start, in seconds.")] = None,
    end: Annotated[Optional[float], typer.Option(help="End, in seconds.")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
) -> None:
    """Transcribe speech in a media file (or a part of it)."""
    # deferred: the recognizers pull numpy, PyAV and faster-whisper
    from ites_agent.speech.recognizers.media import transcribe_media, transcript_json

    transcript = transcribe_media(media, start, end, _settings(ctx))
    if as_json:
        _emit(transcript_json(transcript))
    else:
        typer.echo(transcript.text)


def _texts(texts: list[str] | None) -> list[str]:
    """Texts from the arguments, else one per line of stdin."""
    if texts:
        return texts
    return [line.strip() for line in sys.stdin if line.strip()]


@app.command(cls=_WordsHelp)
def recognize(
    ctx: typer.Context,
    texts: Annotated[Optional[list[str]], typer.Argument(help="Instructions (else stdin).",
                                                         metavar="TEXT")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="One JSON object per line.")] = False,
) -> None:
    """Recognize the task, object and attribute of each instruction."""
    # deferred: the recognizer pulls numpy, ONNX Runtime's MiniLM and spaCy
    from ites_agent.language.tasks import recognizer_for

    recognizer = recognizer_for(_settings(ctx))
    lines = _texts(texts)
    for rec in recognizer.recognize_many(lines) if lines else []:
        if as_json:
            _emit({"text": rec.text, "task": rec.task, "confidence": round(rec.confidence, 4),
                   "object": rec.object, "attribute": rec.attribute})
        else:
            what = " ".join(x for x in (rec.attribute, rec.object) if x) or "-"
            typer.echo(f"{rec.task}\t{rec.confidence:.2f}\t{what}\t{rec.text}")


@app.command(cls=_WordsHelp)
def intent(
    ctx: typer.Context,
    texts: Annotated[Optional[list[str]], typer.Argument(help="Replies (else stdin).",
                                                         metavar="TEXT")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="One JSON object per line.")] = False,
) -> None:
    """Say what the agent understands from each reply."""
    from ites_agent.language.intents import intent_parser  # deferred: numpy, MiniLM

    parse_intent = intent_parser(_settings(ctx))
    for line in _texts(texts):
        parsed = parse_intent(line)
        if as_json:
            _emit(parsed.to_dict())
        else:
            extra = " ".join(f"{k}={v}" for k, v in parsed.to_dict().items()
                             if k not in ("text", "intent") and v is not None)
            typer.echo(f"{parsed.intent}\t{extra}\t{line}")


@app.command()
def train(
    ctx: typer.Context,
    intents: Annotated[bool, typer.Option(
        "--intents", help="Rebuild the reply-intent classifier (models/intents/) instead.")] = False,
) -> None:
    """Rebuild the task recognizer (or with --intents the reply parser) from models/."""
    # deferred: training pulls numpy, scikit-learn and MiniLM's ONNX Runtime
    from ites_agent.language import intents as intent_model
    from ites_agent.language.tasks import train as train_recognizer

    settings = _settings(ctx)
    if intents:
        typer.echo("ites: training the reply-intent classifier (embedding the corpus, "
                   "5 folds for the calibration)...", err=True)
        got = intent_model.train(phrases=intent_model.load_phrases(settings.language.intents_file),
                                 cache_dir=settings.paths.cache_dir)
        typer.echo(f"ites: {got.n_replies} replies, {got.n_features} lexical features, "
                   f"{got.size_bytes / 1024:.0f} KiB in {got.seconds:.1f} s -> {got.out}", err=True)
        _emit({"model": str(got.out), "replies": got.n_replies, "per_intent": got.per_intent,
               "size_bytes": got.size_bytes, "seconds": got.seconds,
               "temperature": got.temperature, "corpus_sha256": got.corpus_sha256})
        return
    typer.echo("ites: training the task recognizer (embedding the corpus)...", err=True)
    report = train_recognizer(settings.language.corpus_dir, settings.language.model_file,
                              settings.paths.cache_dir)
    typer.echo(f"ites: {report.n_sentences} sentences, {report.n_word_features} word features, "
               f"{report.size_bytes / 1024:.0f} KiB in {report.seconds:.1f} s -> {report.out}",
               err=True)
    _emit({"model": str(report.out), "sentences": report.n_sentences,
           "per_label": report.per_label, "size_bytes": report.size_bytes,
           "seconds": report.seconds, "train_accuracy": report.train_accuracy,
           "corpus_sha256": report.corpus_sha256})


@app.command()
def schema() -> None:
    """Print the task model's JSON Schema."""
    from ites_agent.taskmodel import json_schema  # deferred: pydantic

    sys.stdout.write(json.dumps(json_schema(), indent=2) + "\n")


@app.command()
def devices(
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
) -> None:
    """List the cameras and microphones found."""
    from ites_agent.capture.devices import devices_report  # deferred: numpy, OpenCV, PortAudio

    report = devices_report()
    if as_json:
        _emit(report)
        return
    cameras, mics = report["cameras"], report["microphones"]
    typer.echo(f"cameras ({len(cameras)}):")
    for cam in cameras:
        size = f" {cam['width']}x{cam['height']}" if cam.get("width") else ""
        typer.echo(f"  --source {cam['spec']:<10} {cam['name']}{size}")
    typer.echo(f"microphones ({len(mics)}):")
    for mic in mics:
        mark = " (default)" if mic["is_default"] else ""
        typer.echo(f"  {mic['index']:>3}  {mic['name']}, {mic['channels']} ch{mark}")
    for note in report.get("notes", []):
        typer.echo(f"note: {note}", err=True)


# ---------------------------------------------------------------------------------------------
# the interactive app


@app.command()
def teach(
    ctx: typer.Context,
    source: Annotated[str, typer.Option(help="kinect, webcam, replay:FILE (a recording played as a live camera), or a recorded FILE.",
                                        metavar="SOURCE")] = "webcam",
    replies: Annotated[
        Optional[Path], typer.Option(help="JSON-lines script of replies (for tests).")
    ] = None,
    headless: Annotated[bool, typer.Option(help="No screen: drive by --replies.")] = False,
    speed: Annotated[float, typer.Option(help="replay: play X times as fast (2 = twice).",
                                         metavar="X")] = 1.0,
    session_dir: Annotated[Optional[Path], typer.Option(
        "--session", help="replay: the session folder to create, or to resume.")] = None,
    lossless: Annotated[bool, typer.Option(
        "--lossless/--drop-late", help="replay: wait for a slow machine (the delays then say "
        "how late it is), or drop the frames it is late for, as a camera does.")] = True,
    output: Annotated[Optional[Path], typer.Option("--output", "-o", help="Task model file.")] = None,
) -> None:
    """Teach interactively: demonstrate, talk it through, review."""
    # deferred: capture and the session pull numpy and pydantic; the app (below) Textual
    from ites_agent.capture import LIVE_KINDS, open_source_or_fail, parse_spec
    from ites_agent.session import SESSION_FILE, Session

    settings = _settings(ctx)
    kind = parse_spec(source)[0]
    if kind == "replay" and (headless or replies is not None):
        _rehearse(source, speed, replies, output, session_dir, settings, lossless)
        return
    if kind in LIVE_KINDS:
        from ites_agent.tui.app import ItesApp  # deferred: Textual and the voice, ~2 s

        if headless or replies is not None:
            raise ItesError("--headless --replies runs on replay:FILE, a recorded FILE or a "
                            "session, not on a camera")
        options = {"speed": speed, "lossless": lossless} if kind == "replay" else {}
        camera = open_source_or_fail(source, settings, **options)  # no device: one line, at once
        session = _live_session(source, session_dir, settings)
        _run_app(ItesApp(session=session, output=output, settings=settings,
                         live_source=camera, speak=settings.tts.engine != "none"), session,
                 close=camera.close)
        return
    src = Path(source)
    if src.is_dir() and not (src / SESSION_FILE).is_file():
        raise ItesError(f"{src}: a folder that is not a session (give a video or a session)")
    if not src.is_dir() and not src.is_file():
        raise ItesError(f"{src}: no such file (give a video, a session folder, webcam or kinect)")

    def open_source() -> Session:
        from ites_agent.pipeline import open_or_create_session  # deferred: the pipeline's libs

        if src.is_dir():
            return Session.open(src, lock=True)
        return open_or_create_session(video=src, settings=settings)

    if not headless:
        if replies is not None:
            raise ItesError("--replies drives the headless dialogue: add --headless")
        from ites_agent.tui.app import ItesApp  # deferred: Textual and the voice, ~2 s

        if not src.is_dir():
            typer.echo(f"ites: opening {src.name}...", err=True)
        session = open_source()  # a bad video or session: one line, before the app opens
        _run_app(ItesApp(session=session, output=output, settings=settings,
                         start_view="review" if src.is_dir() else "teach",
                         speak=settings.tts.engine != "none"), session)
        return
    if replies is None:
        raise ItesError("ites teach --headless needs --replies FILE (JSON lines)")
    # deferred: the scripted runner pulls the pipeline's and the voice's libraries
    from ites_agent.drivers.script import dialogue_log_path, load_replies, run_script

    script = load_replies(replies)
    session = open_source()
    with _interrupt_leaves_at_once(f"its session keeps what is done: ites review "
                                   f"{session.root} goes on"):
        result = run_script(session, script, output=output, settings=settings)
    log_file = dialogue_log_path(output, session)
    _emit({
        "exit_code": result.code,
        "taskmodel": str(result.taskmodel) if result.taskmodel else None,
        "dialogue_log": str(log_file),
        "session": str(session.root),
        "unanswered": result.unanswered,
    })
    _script_exit(result, session)


def _script_exit(result, session) -> None:
    """The end of a scripted dialogue: why it stopped (on stderr), and its exit code."""
    from ites_agent.drivers.script import EXIT_NO_END, EXIT_REPLIES_RAN_OUT  # deferred: as above

    if result.code == EXIT_REPLIES_RAN_OUT:
        sys.stderr.write(f"ites: replies ran out; unanswered question: {result.unanswered}\n"
                         f"ites: session saved in {session.root}\n")
    elif result.code == EXIT_NO_END:
        sys.stderr.write(f"ites: {'; '.join(result.messages)}; last question: "
                         f"{result.unanswered}\n")
    elif result.code:
        sys.stderr.write(f"ites: error: {'; '.join(result.messages)}\n")
    raise typer.Exit(result.code)


def _live_session(source: str, session_dir: Path | None, settings):
    """The session of a live run: `session_dir` (resumed when it holds one), else a new folder
    named after the source and the time."""
    # deferred: capture and the session pull numpy and pydantic
    from ites_agent.capture import parse_spec
    from ites_agent.session import SESSION_FILE, Session

    if session_dir is not None:
        if (session_dir / SESSION_FILE).is_file():
            return Session.open(session_dir, lock=True)
        return Session.create(session_dir, lock=True)
    kind, arg = parse_spec(source)
    name = f"replay-{Path(str(arg)).stem}" if kind == "replay" else source.replace(":", "")
    stamp = dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    return Session.create(settings.paths.sessions_dir / f"{name}-{stamp}", lock=True)


def _conversation_line(speaker: str, text: str) -> None:
    """One line of a rehearsed conversation on stderr (stdout carries the JSON result)."""
    typer.echo(f"{'agent' if speaker == 'agent' else 'user '}: {text}", err=True)


def _rehearse(source: str, speed: float, replies: Path | None, output: Path | None,
              session_dir: Path | None, settings, lossless: bool = True) -> None:
    """`ites teach --source replay:FILE --headless`: live teaching on the recording played in
    real time, answered by the recording's own voice and the timed --replies."""
    # deferred: the live drivers pull numpy, OpenCV, whisper's and the voice's libraries
    from ites_agent.capture import open_source_or_fail
    from ites_agent.drivers.rehearsal import rehearse
    from ites_agent.drivers.script import load_replies

    script = load_replies(replies) if replies is not None else []
    camera = open_source_or_fail(source, settings, speed=speed,  # a bad recording: one line
                                 lossless=lossless)
    session = _live_session(source, session_dir, settings)
    typer.echo(f"ites: session {session.root}", err=True)
    try:
        result = rehearse(camera, session, script, output=output, settings=settings,
                          show=_conversation_line)
    finally:
        camera.close()
    _emit({
        "exit_code": result.code,
        "taskmodel": str(result.review.taskmodel) if result.review.taskmodel else None,
        "dialogue_log": str(result.log_path),
        "session": str(session.root),
        "unanswered": result.review.unanswered,
        "frames_dropped": result.live.dropped_frames,
        "audio_dropped_s": round(result.live.dropped_audio_s, 3),
    })
    _script_exit(result.review, session)


@app.command()
def record(
    ctx: typer.Context,
    out: Annotated[Path, typer.Argument(help="The recording folder to write.", metavar="OUT")],
    source: Annotated[str, typer.Option(help="kinect, kinect:N, webcam or webcam:N.",
                                        metavar="SOURCE")] = "webcam",
    seconds: Annotated[Optional[float], typer.Option(
        help="Stop after this many seconds (else ctrl+c).", metavar="S")] = None,
) -> None:
    """Record a demonstration from a camera and microphone, to replay with --source replay:OUT."""
    # deferred: capture pulls numpy, OpenCV and PortAudio
    from ites_agent.capture import open_source_or_fail, parse_spec
    from ites_agent.capture.recorder import record_source

    settings = _settings(ctx)
    if parse_spec(source)[0] not in ("kinect", "webcam"):
        raise ItesError(f"--source {source}: ites record records a camera (kinect or webcam); "
                        "a file is a recording already")
    camera = open_source_or_fail(source, settings)  # no device: one line, at once
    typer.echo(f"ites: recording {camera.name} into {out} (ctrl+c to stop)", err=True)
    try:
        recording = record_source(camera, out, seconds, settings=settings)
    finally:
        camera.close()
    _emit({"recording": str(recording.folder), "frames": recording.n_frames,
           "seconds": round(recording.duration_s, 2), "dropped": recording.stats.dropped,
           "replay": f"ites teach --source replay:{recording.folder}"})


@app.command(cls=_WordsHelp)
def review(
    ctx: typer.Context,
    session_dir: Annotated[Path, typer.Argument(help="A saved session folder.",
                                                metavar="SESSION")],
) -> None:
    """Reopen a saved session on the review screen."""
    from ites_agent.session import Session  # deferred: pydantic

    settings = _settings(ctx)
    session = Session.open(_session_folder(session_dir), lock=True)  # refused before the app
    from ites_agent.tui.app import ItesApp  # deferred: the app's libraries take a second

    _run_app(ItesApp(session=session, settings=settings, start_view="review",
                     speak=settings.tts.engine != "none"), session)


def _session_folder(path: Path) -> Path:
    """The session folder a user means: the folder, or the one holding a given session.json;
    any other file is refused naming what it is."""
    from ites_agent.session import SESSION_FILE  # deferred: pydantic

    if path.is_file():
        if path.name == SESSION_FILE:
            return path.parent
        what = "a task model or other file" if path.suffix == ".json" else "a file"
        raise ItesError(f"{path}: {what}, not a session folder (give the folder that holds "
                        f"{SESSION_FILE})")
    return path


def _run_app(app_, session, close=None) -> None:
    """Run the Textual app with the native libraries' log lines going to the session's
    native.log (on the terminal they would paint over the screen); Textual's own shutdown
    then restores the terminal on every way out. A crash inside the app (Textual has printed
    its traceback once the terminal is back) exits with the app's return code.

    `close` (the live source's) runs before anything else once the app is gone, so a
    recording is finished on every way out. A job the user quit in the middle of (stage 1's
    hearing, the hand detector) may still be inside a native library on its worker thread:
    the interpreter's shutdown would pull the library out from under it and its destructors
    abort the process ("terminate called without an active exception", exit 134). Everything
    is saved as it changes (the session resumes where it was), so the process then leaves at
    once instead. The app runs on a loop of its own for that: `asyncio.run` would first wait
    for every worker thread (a whole whisper pass, seconds after ctrl+q)."""
    loop = asyncio.new_event_loop()
    try:
        with native_logs_to(session.path(NATIVE_LOG)):
            app_.run(loop=loop)
    finally:
        if close is not None:
            close()
    typer.echo(_farewell(session), err=True)
    code = app_.return_code or 0
    _leave_at_once_if_busy(code)
    loop.run_until_complete(loop.shutdown_asyncgens())
    loop.close()
    if code:
        raise typer.Exit(code)


def _busy() -> bool:
    """Whether a thread other than the main one (and the stderr filter's) is alive."""
    return any(t.is_alive() for t in threading.enumerate()
               if t is not threading.main_thread() and not is_filter_thread(t))


def _leave_at_once_if_busy(code: int) -> None:
    """End the process now, with `code`, when a worker thread is still at work (a job quit in
    the middle, a recording's hearing begun before its video was refused): the interpreter's
    shutdown would stop the thread inside a native library, whose destructors then abort the
    process ("terminate called without an active exception", exit 134) after the user was
    told what happened. Everything is saved as it changes; a save under way is let finish
    first, and what is still on its way to the terminal is written out."""
    if not _busy():
        return
    WRITING.acquire(timeout=5)
    sys.stdout.flush()
    sys.stderr.flush()
    restore_stderr()
    os._exit(code)


def _farewell(session) -> str:
    """The line left on the terminal when the app closes: where the task model is, or where
    the session is and how to go on with it (over SSH the app's screen is gone by then)."""
    model = session.state.taskmodel_file
    if model and Path(model).is_file():
        return f"ites: task model {model} (session {session.root})"
    return f"ites: session saved in {session.root}; go on with: ites review {session.root}"


# ---------------------------------------------------------------------------------------------
# many recordings, and robot-side formats


@app.command(cls=_WordsHelp)
def batch(
    ctx: typer.Context,
    inputs: Annotated[list[str], typer.Argument(
        help="Recordings: files, folders, globs, or list files (.txt, one a line).",
        metavar="INPUTS")],
    out: Annotated[Path, typer.Option("--out", help="Folder for the outputs and the summary.",
                                      metavar="DIR")],
    workers: Annotated[Optional[int], typer.Option(
        help="Worker processes (Ray actors with --ray); default: one per core.", min=1,
        metavar="N")] = None,
    ray_address: Annotated[Optional[str], typer.Option(
        "--ray", metavar="[ADDRESS]",
        help="Run on Ray: a local cluster, or the cluster at ADDRESS (auto, "
             "ray://host:10001, host:6379).")] = None,
    retries: Annotated[int, typer.Option(help="Tries again after a failure.",
                                         min=0, metavar="K")] = 2,
    replies_dir: Annotated[Optional[Path], typer.Option(
        help="Reply scripts: DIR/<recording stem>.jsonl answers that recording's questions; "
             "a recording without one is encoded as with --yes.", metavar="DIR")] = None,
) -> None:
    """Encode many recordings as `ites encode --yes` does; resumable, a summary at the end."""
    # deferred: the batch pulls the pipeline's libraries, rich and (with --ray) Ray
    from ites_agent.batch import expand_inputs, make_runner, run_batch
    from ites_agent.batch.report import BatchProgress, print_summary
    from ites_agent.batch.runners import LOCAL_CLUSTER

    recordings = expand_inputs(inputs, replies_dir)
    if ray_address is None:
        runner = make_runner("local", workers)
    else:
        runner = make_runner("ray", workers, None if ray_address == LOCAL_CLUSTER else ray_address)
    with BatchProgress(len(recordings)) as progress:
        report = run_batch(recordings, out, _settings(ctx), runner, retries, progress.update)
    print_summary(report)
    _emit(report.to_json())
    if report.counts()["failed"]:
        raise typer.Exit(1)


export_app = typer.Typer(help="Write a task model in a robot-side format.", no_args_is_help=True)
app.add_typer(export_app, name="export")


@export_app.command("bt", cls=_WordsHelp)
def export_bt(
    model_file: Annotated[Path, typer.Argument(help="A task model (JSON).", metavar="TASKMODEL")],
    output: Annotated[Path, typer.Option("--output", "-o", help="The tree (XML).",
                                         metavar="FILE")],
) -> None:
    """A BehaviorTree.CPP v4 tree: one action per task, its skill parameters as ports."""
    # deferred: pydantic (the task model) and behaviortreepy
    from ites_agent import taskmodel
    from ites_agent.export.bt import export_bt as write_tree

    model = taskmodel.read(model_file)
    path = write_tree(model, output)
    typer.echo(f"ites: {len(model.tasks)} tasks -> {path}", err=True)
    _emit({"tree": str(path), "tasks": [t.task for t in model.tasks]})


def _quiet_native_logs() -> None:
    """Keep MediaPipe/TensorFlow Lite's C++ chatter off stderr, which carries our progress."""
    os.environ.setdefault("GLOG_minloglevel", "2")
    os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")  # FFmpeg's own chatter off stderr


def _command_line_error(exc: typer.TyperException) -> None:
    """Exit on an error of the command line itself: `ites` (or `ites export`) alone prints its
    help; a usage error is one line with the command to ask for help, not Click's four-line
    block; any other is one line. Typer's public API names only `TyperException`, so a usage
    error is told by the command context it carries."""
    ctx = getattr(exc, "ctx", None)
    message = exc.format_message()
    if ctx is not None and message == ctx.get_help():  # no arguments: the help, as asked
        typer.echo(message, err=True, color=ctx.color)
    elif hasattr(exc, "ctx"):
        where = ctx.command_path if ctx is not None else "ites"
        sys.stderr.write(f"ites: error: {message} (see {where} --help)\n")
    else:
        sys.stderr.write(f"ites: error: {message}\n")
    sys.exit(exc.exit_code)


def main() -> None:
    """Entry point: run the app, turning user errors into one line on stderr."""
    _quiet_native_logs()
    if len(sys.argv) > 1 and sys.argv[1] not in ("--help", "--version", "schema"):
        filter_native_stderr()
    if len(sys.argv) > 1 and sys.argv[1] == "batch":
        from ites_agent.batch.runners import normalize_ray_flag  # deferred: pydantic, numpy

        sys.argv[2:] = normalize_ray_flag(sys.argv[2:])  # `--ray` with its address left out
    try:
        code = app(standalone_mode=False)
    except typer.TyperException as exc:  # typer's public base of its usage and other errors
        _command_line_error(exc)
    except (typer.Abort, KeyboardInterrupt):  # one Typer did not turn into its code
        code = 130
    except ItesError as exc:
        from ites_agent.config import redact  # deferred: pydantic-settings, see main_options

        sys.stderr.write(f"ites: error: {redact(str(exc))}\n")
        code = exc.exit_code
    if code == 130:  # ctrl+c: Typer (non-standalone mode) returns the code of its Abort
        sys.stderr.write("ites: interrupted\n")
    if isinstance(code, int) and code:  # typer.Exit(n) of a command, an error, an interrupt
        _leave_at_once_if_busy(code)
        sys.exit(code)


if __name__ == "__main__":
    main()
