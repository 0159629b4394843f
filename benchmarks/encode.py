"""End-to-end figures: `ites encode FILE --yes` on the real demonstrations, as a user runs it.

Each encoding is a FRESH process (`python -m ites_agent.cli encode FILE --yes`), so the time
includes the start-up (imports, models) a user waits for. Prints, per demonstration, what was
heard and recognized per step beside the annotation, whether the task sequence equals the
annotated labels exactly, wall time against the video's length (target: <= 0.5x on 2 cores),
CPU time and the process's own peak resident memory (target: < 2 GB).

Then a long recording built from the demos (all of them, played back to back `--rounds` times:
264 s for the default three, 176 s for two) in a temporary folder, never in the repository: the
video streams are remuxed one after the other (no re-encoding, so its frames are the demos' byte
for byte) and the audio, each demo's cut or padded to its video's length, goes to a WAV given
with `--audio`, as a separate microphone would. Its time per second of video beside the demos'
says whether time is linear in length; its peak memory must stay < 2 GB as well.

    .venv/bin/python benchmarks/encode.py [--demos DIR] [--only place,shelf] [--rounds 3]
                                          [--no-long] [--warm]

`--warm` also times a second encoding inside one process (start-up excluded), beside the
fresh figure. The machine's load average is printed with the figures: timings rise with it.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

TARGET_SPEED = 0.5
"""Wall time over the video's length, at most (issue 17)."""
TARGET_PEAK_MB = 2048.0


@dataclass
class Run:
    """One fresh `ites encode` process."""

    model: dict
    wall_s: float
    cpu_s: float
    peak_mb: float
    stages: dict[str, float]
    log: Path


def load_text() -> str:
    """`uptime`'s load averages (1, 5, 15 min) and the CPU count."""
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f}, {five:.2f}, {fifteen:.2f} on {os.cpu_count()} CPUs"


def run_one(video: Path, out_dir: Path, audio: Path | None = None) -> Run:
    """Encode in a fresh child process; its own rusage (wait4) gives CPU and peak RSS."""
    out = out_dir / f"{video.stem}.json"
    session = out_dir / f"{video.stem}-session"
    cmd = [sys.executable, "-m", "ites_agent.cli", "encode", str(video), "--yes", "-o", str(out),
           "--session", str(session)]
    if audio is not None:
        cmd += ["--audio", str(audio)]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            cwd=REPO, env={**os.environ, "HF_HUB_OFFLINE": "1"})
    _, stderr = proc.communicate()
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"encode failed on {video}:\n{stderr}")
    usage = _child_usage.pop()
    return Run(json.loads(out.read_text()), wall, usage[0], usage[1],
               stage_times(session / "log.jsonl"), session / "log.jsonl")


_child_usage: list[tuple[float, float]] = []


def _popen_wait4() -> None:
    """Make subprocess reap children with os.wait4, keeping each child's own rusage.

    Why: RUSAGE_CHILDREN's ru_maxrss is the largest of all children so far, so the second
    demonstration's figure would be the first's when that was larger.
    """
    original = subprocess.Popen._try_wait

    def try_wait(self, wait_flags):  # noqa: ANN001 - subprocess's private signature
        try:
            pid, status, usage = os.wait4(self.pid, wait_flags)
        except ChildProcessError:
            return original(self, wait_flags)
        if pid == self.pid:
            _child_usage.append((usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024))
        return pid, status

    subprocess.Popen._try_wait = try_wait


def stage_times(log: Path) -> dict[str, float]:
    """Seconds (whole, as logged) from the session's creation to the end of each stage."""
    from datetime import datetime

    events = [json.loads(line) for line in log.read_text().splitlines() if line.strip()]
    start = datetime.fromisoformat(events[0]["at"])
    return {e["stage"]: (datetime.fromisoformat(e["at"]) - start).total_seconds()
            for e in events if e.get("event") == "stage"}


def build_long(demos: Path, names: list[str], rounds: int,
               folder: Path) -> tuple[Path, Path, float]:
    """The demos back to back `rounds` times: (video, audio WAV, seconds).

    The video packets are remuxed with shifted timestamps (each demo starts on a key frame, so
    every frame decodes as in its own file); the audio is each demo's track cut or padded to
    its video's length, so the words stay at their frames.
    """
    import av

    from ites_agent.media import probe_video, read_audio, write_wav

    rate = 16000
    sources = [demos / name for name in names] * rounds
    video, audio = folder / "long.webm", folder / "long.wav"
    chunks: list[np.ndarray] = []
    with av.open(str(video), "w") as out:
        with av.open(str(sources[0])) as first:
            stream = out.add_stream_from_template(first.streams.video[0])
        offset = 0
        for src in sources:
            with av.open(str(src)) as container:
                v = container.streams.video[0]
                end = 0
                for packet in container.demux(v):
                    if packet.dts is None:
                        continue
                    end = max(end, packet.pts + (packet.duration or 0))
                    packet.pts += offset
                    packet.dts += offset
                    packet.stream = stream
                    out.mux(packet)
                offset += end
            info = probe_video(src)
            samples = read_audio(src, rate)
            want = int(round(info.n_frames / info.fps * rate))
            samples = samples[:want]
            chunks.append(np.pad(samples, (0, want - len(samples))))
    write_wav(audio, np.concatenate(chunks), rate)
    info = probe_video(video)
    return video, audio, info.n_frames / info.fps


def warm_seconds(video: Path, out_dir: Path) -> float:
    """A second encoding of `video` inside one process (its first one loads the models)."""
    code = (
        "import sys, time; from pathlib import Path\n"
        "from ites_agent.config import load_settings\n"
        "from ites_agent.pipeline.encode import encode_recording\n"
        "v, d, s = Path(sys.argv[1]), Path(sys.argv[2]), load_settings()\n"
        "encode_recording(v, output=d / 'w1.json', session_dir=d / 'w1', settings=s)\n"
        "t = time.perf_counter()\n"
        "encode_recording(v, output=d / 'w2.json', session_dir=d / 'w2', settings=s)\n"
        "print(time.perf_counter() - t)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code, str(video), str(out_dir)], cwd=REPO,
                          capture_output=True, text=True, env={**os.environ, "HF_HUB_OFFLINE": "1"})
    _child_usage.pop()
    if proc.returncode != 0:
        raise SystemExit(f"warm encode failed on {video}:\n{proc.stderr}")
    return float(proc.stdout.split()[-1])


def sequence(model: dict) -> list[str]:
    return [t["_task"] for t in model["task_models"] if t["_task"] != "END"]


def figures(run: Run, duration: float) -> str:
    speed = run.wall_s / duration
    return (f"wall {run.wall_s:.1f} s for {duration:.1f} s of video = {speed:.2f}x its length "
            f"({'<=' if speed <= TARGET_SPEED else '>'} {TARGET_SPEED}x), CPU {run.cpu_s:.1f} s, "
            f"peak RSS {run.peak_mb:.0f} MB ({'<' if run.peak_mb < TARGET_PEAK_MB else '>='} "
            f"{TARGET_PEAK_MB:.0f})")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--demos", type=Path, default=REPO.parent / "shared" / "data" / "demos")
    parser.add_argument("--only", default="", help="comma-separated demo names")
    parser.add_argument("--rounds", type=int, default=3,
                        help="times the demos repeat in the long recording (3: 264 s)")
    parser.add_argument("--no-long", action="store_true", help="skip the long recording")
    parser.add_argument("--warm", action="store_true", help="also time a warm in-process run")
    args = parser.parse_args()
    _popen_wait4()
    gt = json.loads((args.demos / "ground_truth.json").read_text())
    wanted = set(filter(None, args.only.split(",")))
    all_ok = True
    per_second: list[float] = []
    cpu_per_second: list[float] = []
    peaks: list[float] = []
    print(f"before: {load_text()}")
    with tempfile.TemporaryDirectory() as tmp:
        for video in gt["videos"]:
            if wanted and video["name"] not in wanted:
                continue
            path = args.demos / video["file"]
            run = run_one(path, Path(tmp))
            tasks = [t for t in run.model["task_models"] if t["_task"] != "END"]
            got, want = sequence(run.model), [s["label"] for s in video["steps"]]
            ok = got == want
            all_ok &= ok
            duration = video["n_frames"] / video["fps"]
            per_second.append(run.wall_s / duration)
            cpu_per_second.append(run.cpu_s / duration)
            peaks.append(run.peak_mb)
            print(f"== {video['name']}: sequence {'EXACT' if ok else 'WRONG'} "
                  f"({len(got)} tasks, {len(want)} annotated)")
            for i in range(max(len(got), len(want))):
                step = video["steps"][i] if i < len(want) else {}
                task = tasks[i] if i < len(got) else {}
                obj = (task.get("target_object_name") or {}).get("value")
                print(f"  {i + 1}. heard {task.get('_verbal_input')!r:34} -> "
                      f"{task.get('_task', '-'):7} obj={obj!s:6} | annotated "
                      f"{step.get('sentence', step.get('text'))!r} {step.get('label', '-')}")
            print(f"  fresh process: {figures(run, duration)}; {load_text()}")
            if args.warm:
                warm = warm_seconds(path, Path(tmp))
                print(f"  warm, in one process: {warm:.1f} s = {warm / duration:.2f}x its length")
            print("  stages end at (s after the session was made): " + ", ".join(
                f"{k} {v:.0f}" for k, v in run.stages.items()))
        if not args.no_long:
            names = [v["file"] for v in gt["videos"] if not wanted or v["name"] in wanted]
            video, audio, duration = build_long(args.demos, names, args.rounds, Path(tmp))
            try:
                run = run_one(video, Path(tmp), audio)
            except SystemExit as failed:
                last = str(failed).strip().splitlines()[-1:]
                print(f"== long ({duration:.0f} s): ENCODE FAILED: {' '.join(last)}")
                print(f"after: {load_text()}")
                return 1
            expected = [s["label"] for v in gt["videos"]
                        if not wanted or v["name"] in wanted for s in v["steps"]] * args.rounds
            got = sequence(run.model)
            print(f"== long: {' + '.join(names)} x{args.rounds} ({duration:.0f} s, "
                  f"audio by --audio)")
            print(f"  fresh process: {figures(run, duration)}; {load_text()}")
            print("  stages end at: " + ", ".join(f"{k} {v:.0f}" for k, v in run.stages.items()))
            if per_second:
                print(f"  time per second of video: long {run.wall_s / duration:.2f} s, "
                      f"demos {min(per_second):.2f}-{max(per_second):.2f} s (linear when alike; "
                      "the demos pay the start-up over fewer seconds)")
                print(f"  CPU per second of video (less sensitive to the machine's load): long "
                      f"{run.cpu_s / duration:.2f} s, demos {min(cpu_per_second):.2f}-"
                      f"{max(cpu_per_second):.2f} s")
            print(f"  task sequence {'equals' if got == expected else 'DIFFERS from'} the demos' "
                  f"annotations back to back ({len(got)} tasks, {len(expected)} annotated)")
            peaks.append(run.peak_mb)
    print(f"after: {load_text()}")
    print(f"peak RSS: max {max(peaks):.0f} MB" if peaks else "")
    print("ALL EXACT" if all_ok else "SOME SEQUENCES WRONG")
    return 0 if all_ok else 1


if __name__ == "__main__":
    sys.exit(main())
