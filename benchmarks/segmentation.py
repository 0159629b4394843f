"""Segmentation figures: stop-detection errors per demonstration and motion-signal throughput.

Run: `.venv/bin/python benchmarks/segmentation.py` (about 10 minutes on 2 cores, 27 rows; `--asr`
adds the noisereduce measurement with whisper-base, a few minutes more). Other speeds for a stress
test: `--variants 0.4x,0.5x-dup,2x,3x` (any "<speed>x" or "<speed>x-dup" works).

Errors (issue 3): a stop outside every annotated pause, an annotated instruction pause with no
stop, or a second stop in the same pause (which would split a step in two); and, as segment
errors, a segment count other than the number of steps, or an empty first segment (pause (0, 0):
the opening stretch read as a movement, which every user of the recording would be asked to
leave out) where the annotated video opens still. Stops alone do not show the last two: every
stop can lie in a pause while the opening makes one segment too many. Counted for the `ites`
default and the `paper` baseline on each real demonstration and on copies generated here, in a
temporary folder:
  0.6x .. 1.5x played slower / faster (frames blended at the new times, audio tempo-changed with
               its pitch kept), annotations scaled by the speed; "-dup": the nearest frame
               repeated instead of blended (how a player or a starved camera slows video);
  dark         darkened to 45 %, per-frame flicker (+-6 %), auto-exposure jumps (+-20 % every
               4-6 s), Gaussian sensor noise (sigma 4 levels), re-encoded with x264;
  720p         resized to 1280x720.
Side by side: CPU seconds of `segment_video` for each method over every row (decoding, motion
signal, speech, stops; the process's own CPU time, so less sensitive to a shared machine than
wall time), and of the stop detector alone on the same signals. Fair by construction: both
decode the same file with the same code, each method runs once untimed first (models loaded,
imports done), the order alternates (ites first, then paper first: ABAB), and each method
runs `--repeats` times per row (2), its least CPU counting: on a shared machine another job
only ever adds to a run's CPU (cache and core contention), so the least is the fairer figure
(one run each, the two methods differed by -2 to +8 % between identical runs at load 3-7).
Long recording (`--no-long` skips it): the demos played back to back twice (176 s, built as
`benchmarks/encode.py` builds it, audio given as a WAV like `--audio`), its errors counted
against the demos' annotations shifted by the frames before each copy.
The exit status is 1 when any ites row has an error of either kind.
Throughput: frames per second on one core (the process is pinned to one CPU and OpenCV to one
thread) at 1280x720 for decoding alone, for the motion signal alone on decoded frames, and
for both. Timing figures on a shared machine are noisy.

`--workdir DIR` keeps the generated copies in DIR (reused when present) instead of a temporary
folder that is deleted at the end; `--only NAME` runs one demonstration.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

REPO_ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO_ROOT))

from encode import build_long  # noqa: E402  (benchmarks/encode.py: one way to build it)

from ites_agent.config import SegmentationSettings  # noqa: E402
from ites_agent.perception.segmentation import segment_video  # noqa: E402

DEFAULT_DEMOS = REPO_ROOT.parent / "shared" / "data" / "demos"
#: Every copy issue 17 names: slowed, sped up, darkened, resized. A speed copy is named "<speed>x"
#: (frames blended at the new times) or "<speed>x-dup" (the nearest frame repeated).
VARIANTS = ("original", "0.6x", "0.7x", "0.8x", "0.7x-dup", "1.25x", "1.5x", "dark", "720p")
#: The suffix of a speed copy whose frames are repeated rather than blended.
REPEATED = "-dup"


def speed_of(kind: str) -> float | None:
    """The playback speed of a speed copy ("0.7x", "0.7x-dup" -> 0.7), None for the others."""
    kind = kind.removesuffix(REPEATED)
    if kind.endswith("x"):
        try:
            return float(kind[:-1])
        except ValueError:
            return None
    return None


# ----------------------------------------------------------------------------- variants


def _read_video(path: Path) -> tuple[list[np.ndarray], float]:
    import cv2

    cap = cv2.VideoCapture(str(path))
    fps = cap.get(cv2.CAP_PROP_FPS) or 30.0
    frames = []
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        frames.append(frame)
    cap.release()
    return frames, fps


def atempo_factors(tempo: float) -> list[float]:
    """`tempo` as a product of factors in 0.5..2, the range ffmpeg's atempo takes at once."""
    factors = []
    while tempo < 0.5 or tempo > 2.0:
        step = 0.5 if tempo < 0.5 else 2.0
        factors.append(step)
        tempo /= step
    return factors + [tempo]


def _audio_filtered(path: Path, tempo: float | None) -> tuple[np.ndarray, int]:
    """The audio track (float32, channels x samples), tempo-changed with its pitch kept."""
    import av

    with av.open(str(path)) as container:
        stream = container.streams.audio[0]
        rate = stream.rate
        graph = av.filter.Graph()
        nodes = [graph.add_abuffer(template=stream)]
        if tempo is not None:
            for factor in atempo_factors(tempo):
                nodes.append(graph.add("atempo", f"{factor}"))
        fmt = f"sample_fmts=fltp:sample_rates={rate}:channel_layouts=stereo"
        nodes.append(graph.add("aformat", fmt))
        nodes.append(graph.add("abuffersink"))
        for a, b in zip(nodes, nodes[1:], strict=False):
            a.link_to(b)
        graph.configure()
        chunks: list[np.ndarray] = []

        def drain() -> None:
            while True:
                try:
                    chunks.append(graph.pull().to_ndarray())
                except (av.BlockingIOError, av.EOFError):
                    return

        for frame in container.decode(stream):
            graph.push(frame)
            drain()
        graph.push(None)
        drain()
    return np.concatenate(chunks, axis=1).astype(np.float32), rate


def _write_video(
    path: Path, frames, fps: float, size: tuple[int, int], audio: np.ndarray, rate: int
) -> None:
    """H.264 (x264 ultrafast, crf 20) + AAC in Matroska."""
    import av

    with av.open(str(path), "w") as out:
        vs = out.add_stream("libx264", rate=int(round(fps)))
        vs.width, vs.height = size
        vs.pix_fmt = "yuv420p"
        vs.options = {"preset": "ultrafast", "crf": "20"}
        aus = out.add_stream("aac", rate=rate)
        aus.layout = "stereo"
        for frame in frames:
            for packet in vs.encode(av.VideoFrame.from_ndarray(frame, format="bgr24")):
                out.mux(packet)
        for packet in vs.encode(None):
            out.mux(packet)
        step = 1024 * 8
        for i in range(0, audio.shape[1], step):
            chunk = np.ascontiguousarray(audio[:, i : i + step])
            af = av.AudioFrame.from_ndarray(chunk, format="fltp", layout="stereo")
            af.sample_rate = rate
            for packet in aus.encode(af):
                out.mux(packet)
        for packet in aus.encode(None):
            out.mux(packet)


def _retimed(frames: list[np.ndarray], speed: float, blend: bool = True):
    """Frames of the video played `speed` times as fast, blended at the new sampling times, or
    (`blend=False`) the nearest frame, as a player or a camera that repeats frames shows it."""
    import cv2

    n_out = int(len(frames) / speed)
    for j in range(n_out):
        t = j * speed
        i = int(t)
        w = t - i
        if not blend:
            yield frames[min(int(round(t)), len(frames) - 1)]
        elif w < 1e-3 or i + 1 >= len(frames):
            yield frames[min(i, len(frames) - 1)]
        else:
            yield cv2.addWeighted(frames[i], 1.0 - w, frames[i + 1], w, 0.0)


def _darkened(frames: list[np.ndarray], fps: float, seed: int = 0):
    """Darker, flickering, exposure-jumping, noisy frames (deterministic for a seed)."""
    rng = np.random.default_rng(seed)
    exposure = 1.0
    next_jump = int(4 * fps)
    for k, frame in enumerate(frames):
        if k == next_jump:
            exposure = float(rng.choice([0.8, 1.2])) if exposure == 1.0 else 1.0
            next_jump = k + int(rng.uniform(4, 6) * fps)
        flicker = 1.0 + 0.06 * np.sin(2 * np.pi * k * 0.37) * rng.uniform(0.5, 1.0)
        gain = 0.45 * exposure * flicker
        noise = rng.normal(0.0, 4.0, frame.shape).astype(np.float32)
        noisy = frame.astype(np.float32) * gain + noise
        yield np.clip(noisy, 0, 255).astype(np.uint8)


def make_variant(src: Path, dst: Path, kind: str) -> Path:
    """Write the `kind` copy of `src` to `dst` (see the module docstring)."""
    import cv2

    frames, fps = _read_video(src)
    h, w = frames[0].shape[:2]
    tempo = speed_of(kind)
    audio, rate = _audio_filtered(src, tempo)
    if tempo is not None:
        out = _retimed(frames, tempo, blend=not kind.endswith(REPEATED))
        size = (w, h)
    elif kind == "dark":
        out = _darkened(frames, fps)
        size = (w, h)
    elif kind == "720p":
        out = (cv2.resize(f, (1280, 720), interpolation=cv2.INTER_CUBIC) for f in frames)
        size = (1280, 720)
    else:
        raise ValueError(kind)
    _write_video(dst, out, fps, size, audio, rate)
    return dst


def scaled_truth(video: dict, kind: str) -> dict:
    """The annotations of a copy: frame numbers divided by the speed for the retimed ones."""
    speed = speed_of(kind) or 1.0
    keys = ("pause_start", "pause_end", "stop_frame", "speech_start", "speech_end")
    steps = [{k: int(round(s[k] / speed)) for k in keys} for s in video["steps"]]
    return {"name": video["name"], "steps": steps, "n_frames": int(video["n_frames"] / speed)}


def joined_truth(videos: list[dict], rounds: int) -> dict:
    """The annotations of the videos played back to back `rounds` times: each copy's frame
    numbers shifted by the frames of the copies before it."""
    keys = ("pause_start", "pause_end", "stop_frame", "speech_start", "speech_end")
    steps, offset = [], 0
    for video in videos * rounds:
        steps += [{k: s[k] + offset for k in keys} for s in video["steps"]]
        offset += int(video["n_frames"])
    return {"name": "long", "steps": steps, "n_frames": offset}


# ----------------------------------------------------------------------------- errors


@dataclass
class Errors:
    """Segmentation errors of one run, by kind."""

    outside: int
    missed: int
    duplicate: int

    @property
    def total(self) -> int:
        """All errors."""
        return self.outside + self.missed + self.duplicate

    def __str__(self) -> str:
        detail = []
        if self.outside:
            detail.append(f"{self.outside} outside")
        if self.missed:
            detail.append(f"{self.missed} missed")
        if self.duplicate:
            detail.append(f"{self.duplicate} extra")
        return f"{self.total}" + (f" ({', '.join(detail)})" if detail else "")


def count_errors(stops: list[int], truth: dict, tolerance: int = 0) -> Errors:
    """Stops outside every pause, pauses with no stop, and extra stops inside a pause."""
    pauses = [(s["pause_start"] - tolerance, s["pause_end"] + tolerance) for s in truth["steps"]]
    hits = [0] * len(pauses)
    outside = 0
    for f in stops:
        inside = [i for i, (a, b) in enumerate(pauses) if a <= f <= b]
        if not inside:
            outside += 1
        for i in inside:
            hits[i] += 1
    missed = sum(1 for h in hits if h == 0)
    duplicate = sum(h - 1 for h in hits if h > 1)
    return Errors(outside, missed, duplicate)


def segment_errors(result, truth: dict) -> list[str]:
    """What is wrong with the segments themselves (empty when nothing): a count other than the
    steps', and an empty opening segment (pause (0, 0)) where the first annotated pause starts
    at frame 0, i.e. the video opens still and that stretch is the first step's pause."""
    problems = []
    steps = truth["steps"]
    if len(result.segments) != len(steps):
        problems.append(f"{len(result.segments)} segments for {len(steps)} steps")
    opens_still = bool(steps) and steps[0]["pause_start"] == 0
    if opens_still and result.segments and result.segments[0].pause == (0, 0):
        problems.append("empty opening segment")
    return problems


def speech_inside_pauses(result, truth: dict) -> int:
    """Segments whose pause does not contain that step's annotated speech midpoint."""
    bad = 0
    steps = truth["steps"]
    if len(result.segments) != len(steps):
        return max(len(result.segments), len(steps))
    for seg, step in zip(result.segments, steps, strict=False):
        mid = (step["speech_start"] + step["speech_end"]) / 2
        if not seg.pause[0] <= mid <= seg.pause[1]:
            bad += 1
    return bad


def latencies(result, truth: dict) -> tuple[list[float], list[float]]:
    """Seconds from each annotated pause start to the live "hand stopped" (the opening stretch
    left out: the stream starts there), and from each pause end to "moving again"."""
    from ites_agent.perception.streaming import HandMoving, HandStopped, replay

    _, events = replay(result.signal, result.fps, result.speech)
    stopped = [e.decided_frame for e in events if isinstance(e, HandStopped)]
    moving = [e.decided_frame for e in events if isinstance(e, HandMoving)]
    fps = result.fps
    stop_lat, move_lat = [], []
    for i, step in enumerate(truth["steps"]):
        a, b = step["pause_start"], step["pause_end"]
        if i > 0:
            hits = [f for f in stopped if a - 0.5 * fps <= f <= b]
            stop_lat.append((hits[0] - a) / fps if hits else float("inf"))
        hits = [f for f in moving if b - 0.5 * fps <= f <= b + 1.5 * fps]
        move_lat.append((hits[0] - (b + 1)) / fps if hits else float("inf"))
    return stop_lat, move_lat


def detection_seconds(result, settings: SegmentationSettings, repeats: int = 3) -> float:
    """CPU seconds of the stop detector alone on the result's signal (best of `repeats`)."""
    from ites_agent.perception.stops import detect_stops

    best = float("inf")
    for _ in range(repeats):
        t0 = time.process_time()
        detect_stops(result.signal, result.fps, speech=result.speech or None, settings=settings)
        best = min(best, time.process_time() - t0)
    return best


def _seconds(x: float) -> str:
    return "miss" if x == float("inf") else f"{x:.2f}s"


# ----------------------------------------------------------------------------- recognizer


def _words(text: str) -> list[str]:
    import re

    return re.sub(r"[^a-z' ]", " ", text.lower()).split()


def word_errors(ref: str, hyp: str) -> tuple[int, int]:
    """(edit distance in words, words in the reference)."""
    r, h = _words(ref), _words(hyp)
    d = list(range(len(h) + 1))
    for i in range(1, len(r) + 1):
        prev, d[0] = d[0], i
        for j in range(1, len(h) + 1):
            cur = min(d[j] + 1, d[j - 1] + 1, prev + (r[i - 1] != h[j - 1]))
            prev, d[j] = d[j], cur
    return d[len(h)], len(r)


def asr_figures(demos: Path, videos: list[dict]) -> None:
    """Word error rate of whisper-base on the instruction clips, with and without noisereduce,
    on the real audio and with white noise added at 10 dB SNR."""
    from ites_agent.media import read_audio
    from ites_agent.speech.cutting import instruction_audio
    from ites_agent.speech.recognizers.whisper import WhisperRecognizer

    recognizer = WhisperRecognizer()
    rng = np.random.default_rng(0)
    totals: dict[tuple[str, bool], list[int]] = {}
    for video in videos:
        path = demos / video["file"]
        result = segment_video(path, settings=SegmentationSettings())
        clean = read_audio(path, 16000)
        spoken = np.concatenate([clean[int(a * 16000) : int(b * 16000)] for a, b in result.speech])
        sigma = np.sqrt(float(np.mean(spoken**2)) / 10 ** (10 / 10))  # 10 dB below the speech
        noisy = clean + rng.normal(0, sigma, clean.shape).astype(np.float32)
        for seg, step in zip(result.segments, video["steps"], strict=False):
            ref = step.get("sentence") or step["text"]
            for condition, audio in (("real", clean), ("noise 10 dB", noisy)):
                for nr in (False, True):
                    clip = instruction_audio(audio, result, seg, noise_reduction=nr)
                    hyp = recognizer.transcribe(clip, 16000).text
                    e, n = word_errors(ref, hyp)
                    acc = totals.setdefault((condition, nr), [0, 0])
                    acc[0] += e
                    acc[1] += n
    for (condition, nr), (e, n) in sorted(totals.items()):
        state = "on " if nr else "off"
        print(
            f"whisper-base WER on instruction clips, {condition:11} noisereduce={state}: "
            f"{100 * e / max(n, 1):.1f} % ({e}/{n} words)"
        )


# ----------------------------------------------------------------------------- throughput


def throughput(video_720p: Path, n_frames: int = 300) -> dict[str, float]:
    """Frames per second on one core: decoding alone, motion alone, both."""
    import cv2

    from ites_agent.perception.motion import MotionMeter, luma_frames

    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    cv2.setNumThreads(1)

    frames = []
    t0 = time.perf_counter()
    for _, luma, limited in luma_frames(video_720p):  # the decoding segment_video does
        frames.append((luma, limited))
        if len(frames) == n_frames:
            break
    decode_s = time.perf_counter() - t0
    n = len(frames)
    shape = frames[0][0].shape

    meter = MotionMeter(shape, compensate=True)
    t0 = time.perf_counter()
    for luma, limited in frames:
        meter.push(luma, limited)
    motion_s = time.perf_counter() - t0

    paper = MotionMeter(shape, compensate=False)
    t0 = time.perf_counter()
    for luma, limited in frames:
        paper.push(luma, limited)
    paper_s = time.perf_counter() - t0

    return {
        "frames": n,
        "size": f"{shape[1]}x{shape[0]}",
        "decode_fps": n / decode_s,
        "motion_fps": n / motion_s,
        "motion_paper_fps": n / paper_s,
        "decode_and_motion_fps": n / (decode_s + motion_s),
        "decode_ms": 1000 * decode_s / n,
        "motion_ms": 1000 * motion_s / n,
    }


def long_row(demos: Path, videos: list[dict], workdir: Path, rounds: int = 2) -> bool:
    """Errors of both methods on the demos back to back (reused from `workdir` when there);
    True when ites has any."""
    folder = workdir / f"long_x{rounds}"
    video, audio = folder / "long.webm", folder / "long.wav"
    if not (video.is_file() and audio.is_file()):
        folder.mkdir(parents=True, exist_ok=True)
        video, audio, _ = build_long(demos, [v["file"] for v in videos], rounds, folder)
    truth = joined_truth(videos, rounds)
    cells = []
    failed = False
    for method in ("ites", "paper"):
        result = segment_video(video, audio=audio, settings=SegmentationSettings(method=method))
        errors = count_errors(result.stops, truth)
        problems = segment_errors(result, truth)
        if method == "ites":
            failed = bool(errors.total or problems)
        cells.append(
            f"{method} {errors} ({len(result.segments)} segments"
            + (f"; {'; '.join(problems)}" if problems else "") + ")"
        )
    seconds = truth["n_frames"] / float(videos[0].get("fps") or 30.0)
    print(
        f"long recording ({'+'.join(v['name'] for v in videos)} x{rounds}, {seconds:.0f} s, "
        f"{len(truth['steps'])} steps, audio as a WAV): errors " + ", ".join(cells)
        + ("  ERROR ites" if failed else ""),
        flush=True,
    )
    return failed


# ----------------------------------------------------------------------------- main


def main() -> int:
    """Print the figures; 0 when every ites row is right, 1 when one has an error."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    demos = Path(os.environ.get("ITES_DEMOS_DIR", DEFAULT_DEMOS))
    parser.add_argument("--demos", type=Path, default=demos)
    parser.add_argument("--workdir", type=Path, default=None)
    parser.add_argument("--only", default=None)
    parser.add_argument("--variants", default=",".join(VARIANTS))
    parser.add_argument("--no-throughput", action="store_true")
    parser.add_argument("--no-long", action="store_true", help="skip the long recording")
    parser.add_argument(
        "--repeats", type=int, default=2,
        help="runs of each method per row for the side-by-side CPU (the least counts)",
    )
    parser.add_argument("--asr", action="store_true", help="also measure noisereduce with whisper")
    args = parser.parse_args()

    truth_file = args.demos / "ground_truth.json"
    if not truth_file.is_file():
        print(f"no demonstrations in {args.demos} (ground_truth.json missing)", file=sys.stderr)
        return 1
    videos = json.loads(truth_file.read_text())["videos"]
    if args.only:
        videos = [v for v in videos if v["name"] == args.only]
    kinds = [k for k in args.variants.split(",") if k]

    tmp = None
    if args.workdir is None:
        tmp = tempfile.TemporaryDirectory(prefix="ites-seg-bench-")
        workdir = Path(tmp.name)
    else:
        workdir = args.workdir
        workdir.mkdir(parents=True, exist_ok=True)

    if args.asr:
        asr_figures(args.demos, videos)
    print(
        f"{'demo':7} {'copy':9} {'steps':>5} | {'ites errors':14} {'segs':>4} {'speech':>6} "
        f"{'stop lat':>8} {'move lat':>8} | {'paper errors':22} {'segs':>4}"
    )
    totals = {"ites": 0, "paper": 0}
    segment_totals = {"ites": 0, "paper": 0}
    cpu = {"ites": 0.0, "paper": 0.0}
    detect = {"ites": 0.0, "paper": 0.0}
    frames_total = 0
    rows_with_errors: list[str] = []
    all_stop: list[float] = []
    all_move: list[float] = []
    plain_stop: list[float] = []
    plain_move: list[float] = []
    last_720p: Path | None = None
    for method in ("ites", "paper"):  # untimed: models and imports load here, not in a row
        segment_video(args.demos / videos[0]["file"], settings=SegmentationSettings(method=method))
    rows = 0
    try:
        for video in videos:
            src = args.demos / video["file"]
            for kind in kinds:
                if kind == "original":
                    path = src
                else:
                    path = workdir / f"{video['name']}_{kind}.mkv"
                    if not path.is_file():
                        t0 = time.perf_counter()
                        make_variant(src, path, kind)
                        took = time.perf_counter() - t0
                        print(f"  (made {path.name} in {took:.1f} s)", file=sys.stderr)
                if kind == "720p":
                    last_720p = path
                truth = scaled_truth(video, kind)
                row = {}
                order = ("ites", "paper") if rows % 2 == 0 else ("paper", "ites")  # ABAB
                rows += 1
                spent: dict[str, list[float]] = {"ites": [], "paper": []}
                results = {}
                for _ in range(max(1, args.repeats)):
                    for method in order:
                        t0 = time.process_time()
                        results[method] = segment_video(
                            path, settings=SegmentationSettings(method=method)
                        )
                        spent[method].append(time.process_time() - t0)
                    order = order[::-1]
                for method in ("ites", "paper"):
                    cpu[method] += min(spent[method])
                    settings = SegmentationSettings(method=method)
                    result = results[method]
                    detect[method] += detection_seconds(result, settings)
                    errors = count_errors(result.stops, truth)
                    problems = segment_errors(result, truth)
                    totals[method] += errors.total
                    segment_totals[method] += len(problems)
                    row[method] = (errors, result, problems)
                frames_total += row["ites"][1].n_frames
                ites_err, ites_res, ites_problems = row["ites"]
                paper_err, paper_res, _ = row["paper"]
                if ites_err.total or ites_problems:
                    rows_with_errors.append(f"{video['name']} {kind}")
                speech_bad = speech_inside_pauses(ites_res, truth)
                stop_lat, move_lat = latencies(ites_res, truth)
                all_stop.extend(stop_lat)
                all_move.extend(move_lat)
                if kind in ("original", "720p"):
                    plain_stop.extend(stop_lat)
                    plain_move.extend(move_lat)
                print(
                    f"{video['name']:7} {kind:9} {len(truth['steps']):>5} | {str(ites_err):14} "
                    f"{len(ites_res.segments):>4} {speech_bad:>6} "
                    f"{_seconds(max(stop_lat)):>8} {_seconds(max(move_lat)):>8}"
                    f" | {str(paper_err):22} {len(paper_res.segments):>4}"
                    + (f"  ERROR ites: {'; '.join(ites_problems)}" if ites_problems else ""),
                    flush=True,
                )
        if not args.no_long:
            if long_row(args.demos, videos, workdir):
                rows_with_errors.append("long recording")
        print(
            f"total errors: ites {totals['ites']}, paper {totals['paper']} (stops); segment "
            f"errors (count, empty opening): ites {segment_totals['ites']}, paper "
            f"{segment_totals['paper']} ({len(rows_with_errors)} of the ites rows with errors"
            + (f": {', '.join(rows_with_errors)})" if rows_with_errors else ")")
        )
        print(
            f"side by side, CPU seconds for all {frames_total} frames (decode, motion signal, "
            f"speech, stops): ites {cpu['ites']:.1f} s, paper {cpu['paper']:.1f} s "
            f"({'not slower' if cpu['ites'] <= cpu['paper'] else 'SLOWER'}); stop detection "
            f"alone on the signal: ites {1e6 * detect['ites'] / frames_total:.0f} us/frame, "
            f"paper {1e6 * detect['paper'] / frames_total:.0f} us/frame"
        )
        print(
            "(segs: segments found; speech: segments whose pause misses the step's speech; "
            "stop/move lat: worst delay of the live detector's \"hand stopped\" after an annotated "
            "pause start, and of \"moving again\" after its end)"
        )
        if plain_stop:
            print(
                f"live latency, originals and 720p: hand stopped <= {max(plain_stop):.2f} s, "
                f"moving again <= {max(plain_move):.2f} s"
            )
        if all_stop:
            in_stop = sum(x <= 0.5 for x in all_stop)
            in_move = sum(x <= 0.3 for x in all_move)
            print(
                f"live latency, every row: hand stopped within 0.5 s for {in_stop}/{len(all_stop)} "
                f"pauses, moving again within 0.3 s for {in_move}/{len(all_move)} "
                "(\"miss\": no live event near the annotation; the final decision still right)"
            )

        if not args.no_throughput:
            target = last_720p
            if target is None:
                target = workdir / f"{videos[0]['name']}_720p.mkv"
                if not target.is_file():
                    make_variant(args.demos / videos[0]["file"], target, "720p")
            figures = throughput(target)
            print(
                "throughput at {size}, one core, {frames} frames: decode {decode_fps:.0f} fps "
                "({decode_ms:.2f} ms/frame), motion {motion_fps:.0f} fps "
                "({motion_ms:.2f} ms/frame; paper signal {motion_paper_fps:.0f} fps), "
                "decode+motion {decode_and_motion_fps:.0f} fps".format(**figures)
            )
            verdict = "cheaper" if figures["motion_ms"] < figures["decode_ms"] else "NOT cheaper"
            print(f"motion signal is {verdict} than decoding")
    finally:
        if tmp is not None:
            tmp.cleanup()
    return 1 if rows_with_errors else 0


if __name__ == "__main__":
    raise SystemExit(main())
