"""`ites batch` on real recordings: serially, on the process pool and on a local Ray cluster.

Six recordings: the three real demonstrations and three perturbed copies made here (darker,
smaller, both), each cut to its first CLIP_S seconds so that the three runs fit in a test
session. Each mode encodes them once; the task models must be byte for byte the same in every
mode. In the pool run and in the Ray run a worker is killed (SIGKILL) while it encodes; the
recording it held is retried and the run completes. Everything is real: the encode path of
`ites encode --yes`, spawn workers, a Ray cluster started with ray.init(num_cpus=2).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from dialogue_support import trim_recording

from ites_agent import taskmodel
from ites_agent.batch import expand_inputs, make_runner, run_batch
from ites_agent.batch.dataset import DATASET_FILE
from ites_agent.batch.jobs import RESULT_FILE, SESSION_DIR
from ites_agent.config import load_settings
from ites_agent.session import LOCK_FILE

pytestmark = [pytest.mark.demos, pytest.mark.slow]

CLIP_S = 8.0
KILL_AFTER_S = 3.0


def perturbed_copy(src: Path, dest: Path, seconds: float, gain: float = 1.0,
                   scale: float = 1.0) -> Path:
    """The first `seconds` of a recording (cut by `trim_recording`), its video darkened by
    `gain` and resized by `scale` (re-encoded with PyAV), its audio packets copied as they are."""
    import av
    import cv2

    cut = trim_recording(src, dest.with_name(f"{dest.stem}.cut{dest.suffix}"), seconds)
    if gain == 1.0 and scale == 1.0:
        return cut.rename(dest)
    with av.open(str(cut)) as inp, av.open(str(dest), "w") as out:
        vin, ain = inp.streams.video[0], inp.streams.audio[0]
        size = (int(round(vin.width * scale / 2)) * 2, int(round(vin.height * scale / 2)) * 2)
        vout = out.add_stream("libvpx", rate=round(float(vin.average_rate or 30)))
        vout.width, vout.height, vout.pix_fmt = *size, "yuv420p"
        vout.options = {"deadline": "realtime", "cpu-used": "8"}
        aout = out.add_stream_from_template(ain)
        for packet in inp.demux(vin, ain):
            if packet.stream is ain:
                if packet.dts is not None:
                    packet.stream = aout
                    out.mux(packet)
                continue
            for frame in packet.decode():
                rgb = cv2.resize(frame.to_ndarray(format="rgb24"), size,
                                 interpolation=cv2.INTER_AREA)
                rgb = np.clip(rgb.astype(np.float32) * gain, 0, 255).astype(np.uint8)
                out.mux(vout.encode(av.VideoFrame.from_ndarray(rgb, format="rgb24")))
        out.mux(vout.encode(None))
    cut.unlink()
    return dest


@pytest.fixture(scope="module")
def recordings(demos_dir, tmp_path_factory) -> list[Path]:
    folder = tmp_path_factory.mktemp("batch-recordings")
    made = []
    for name, gain, scale in [("place", 1.0, 1.0), ("shelf", 1.0, 1.0), ("throw", 1.0, 1.0),
                              ("place-dark", 0.6, 1.0), ("shelf-small", 1.0, 0.75),
                              ("throw-dark-small", 0.7, 0.75)]:
        src = demos_dir / f"{name.split('-')[0]}.webm"
        made.append(perturbed_copy(src, folder / f"{name}.webm", CLIP_S, gain, scale))
    return made


class WorkerKiller:
    """Kills (SIGKILL) the first worker process seen encoding under `out`: the pid in the
    session lock of a recording not done yet, once that lock is `KILL_AFTER_S` old (the lock
    is taken when the attempt opens its session). The pid is never this test's own."""

    def __init__(self, out: Path) -> None:
        self.out = out
        self.killed: tuple[int, str] | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set() and self.killed is None:
            for lock in self.out.glob(f"recordings/*/{SESSION_DIR}/{LOCK_FILE}"):
                try:
                    pid = int(lock.read_text().split()[0])
                    age = time.time() - lock.stat().st_mtime
                except (OSError, ValueError, IndexError):
                    continue
                folder = lock.parent.parent
                if pid == os.getpid() or age < KILL_AFTER_S or (folder / RESULT_FILE).exists():
                    continue  # ours, just started, or done (its lock file stays behind)
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:
                    continue
                self.killed = (pid, folder.name)
                return
            time.sleep(0.2)

    def stop(self) -> tuple[int, str] | None:
        """Stop watching; returns (pid, recording folder name) of the worker killed, if any."""
        self._stop.set()
        self._thread.join(5)
        return self.killed


def _models(report) -> dict[str, str]:
    return {Path(r.video).name: Path(r.taskmodel).read_text() for r in report.results}


@pytest.fixture(scope="module")
def settings():
    return load_settings()


@pytest.fixture(scope="module")
def serial(recordings, settings, tmp_path_factory):
    out = tmp_path_factory.mktemp("batch-serial")
    return run_batch(expand_inputs([str(p) for p in recordings]), out, settings,
                     make_runner("serial"), retries=0)


@pytest.fixture(scope="module")
def pool(recordings, settings, tmp_path_factory):
    out = tmp_path_factory.mktemp("batch-pool")
    killer = WorkerKiller(out)
    report = run_batch(expand_inputs([str(p) for p in recordings]), out, settings,
                       make_runner("local", 2), retries=2)
    return report, killer.stop()


@pytest.fixture(scope="module")
def on_ray(recordings, settings, tmp_path_factory):
    ray = pytest.importorskip("ray")
    out = tmp_path_factory.mktemp("batch-ray")
    ray.init(num_cpus=2, log_to_driver=False)
    try:
        killer = WorkerKiller(out)
        report = run_batch(expand_inputs([str(p) for p in recordings]), out, settings,
                           make_runner("ray", 2), retries=2)
        return report, killer.stop()
    finally:
        ray.shutdown()


def test_serial_encodes_all_six(serial):
    assert [r.status for r in serial.results] == ["done"] * 6, [r.error for r in serial.results]
    for r in serial.results:
        model = taskmodel.read(r.taskmodel)
        assert model.tasks and [t.task for t in model.tasks] == r.tasks
        assert (Path(r.folder) / RESULT_FILE).is_file()


def test_pool_survives_a_killed_worker_with_identical_task_models(serial, pool):
    report, killed = pool
    assert killed is not None, "no worker was seen encoding"
    assert [r.status for r in report.results] == ["done"] * 6, [r.error for r in report.results]
    victim = next(r for r in report.results if Path(r.folder).name == killed[1])
    assert victim.attempts >= 2
    assert _models(report) == _models(serial)
    assert report.workers == 2


def test_ray_survives_a_killed_actor_with_identical_task_models(serial, on_ray):
    report, killed = on_ray
    assert killed is not None, "no Ray actor was seen encoding"
    assert [r.status for r in report.results] == ["done"] * 6, [r.error for r in report.results]
    victim = next(r for r in report.results if Path(r.folder).name == killed[1])
    assert victim.attempts >= 2
    assert _models(report) == _models(serial)


def test_nothing_half_written(pool):
    report, _ = pool
    out = Path(report.out)
    assert not list(out.rglob(".*.tmp"))
    for folder in (out / "recordings").iterdir():
        assert (folder / RESULT_FILE).is_file()


def test_dataset_has_one_row_per_step(serial):
    table = pq.read_table(Path(serial.out) / DATASET_FILE)
    rows = table.to_pylist()
    assert len(rows) == sum(r.n_tasks for r in serial.results)
    for r in serial.results:
        mine = [row for row in rows if row["recording"] == r.video]
        assert [row["task"] for row in mine] == r.tasks
        model = taskmodel.read(r.taskmodel)
        for row, task in zip(mine, model.tasks, strict=True):
            assert row["transcript"] == task.verbal_input
            assert row["start_s"] == task.segment.start_s and row["end_s"] == task.segment.end_s
            assert row["confidence"] == task.recognition["confidence"]
            params = json.loads(row["parameters_json"])
            assert params["hand_laterality"]["value"] == row["hand_laterality"]
            assert sorted(row["empty_parameters"]) == sorted(
                n for n, p in task.parameters.items() if p.value is None)


def test_cli_run_again_skips_everything(recordings, pool):
    report, _ = pool
    run = subprocess.run([sys.executable, "-m", "ites_agent.cli", "batch",
                          *[str(p) for p in recordings], "--out", report.out, "--workers", "2"],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    summary = json.loads(run.stdout)
    assert summary["skipped"] == 6 and summary["done"] == 0 and summary["failed"] == 0
    assert [r["taskmodel"] for r in summary["recordings"]] == [r.taskmodel for r in report.results]
    assert "6 skipped" in run.stderr  # the table on stderr


def test_reply_script_answers_its_recording(recordings, serial, settings, tmp_path):
    """A recording with DIR/<stem>.jsonl is encoded by the scripted dialogue (`ites teach
    --headless --replies`); saying yes to everything gives what --yes gives."""
    replies = tmp_path / "replies"
    replies.mkdir()
    (replies / "place.jsonl").write_text('{"say": "yes", "repeat": true}\n')
    place = next(p for p in recordings if p.name == "place.webm")
    report = run_batch(expand_inputs([str(place)], replies), tmp_path / "out", settings,
                       make_runner("serial"), retries=0)
    (result,) = report.results
    assert result.status == "done", result.error
    assert (Path(result.folder) / "taskmodel.dialogue.jsonl").is_file()  # the dialogue's log
    want = next(r for r in serial.results if Path(r.video).name == "place.webm")
    assert result.key != want.key  # the script is part of the key
    assert Path(result.taskmodel).read_text() == Path(want.taskmodel).read_text()
