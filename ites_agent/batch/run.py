"""A batch: skip what is done, run the rest on a runner, retry failures, write the summary.

Why rounds: a runner hands back one result per job it ran; a job that failed (its own error,
or its worker died) is run again in the next round on a fresh pool, until it has had
`retries` more attempts, and is then reported with its one-line error. A round that loses
jobs it never started (a broken pool drops its queue) charges them nothing. Every done job
wrote its own result atomically, so a batch killed at any moment and started again skips
what was finished and redoes only the rest.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ites_agent.batch.dataset import write_dataset
from ites_agent.batch.inputs import Recording
from ites_agent.batch.jobs import Job, JobResult, attempts, done_result, make_jobs
from ites_agent.batch.runners import Runner
from ites_agent.config import Settings
from ites_agent.private_files import atomic_write_text, ensure_dir

SUMMARY_FILE = "summary.json"
DEFAULT_RETRIES = 2
#: Rounds at most, per allowed attempt: bounds a batch whose pool keeps breaking before it
#: starts anything.
_ROUNDS_PER_ATTEMPT = 3

#: on_result(result, finished, total): called as each job is settled.
OnResult = Callable[[JobResult, int, int], None]


@dataclass
class BatchReport:
    """What a batch did: one result per recording, and where the outputs are."""

    out: str
    runner: str
    workers: int
    seconds: float
    results: list[JobResult] = field(default_factory=list)
    dataset: str | None = None

    def counts(self) -> dict[str, int]:
        """Recordings per status."""
        out = {"done": 0, "skipped": 0, "failed": 0}
        for r in self.results:
            out[r.status] += 1
        return out

    def to_json(self) -> dict[str, Any]:
        """The summary (stdout and out/summary.json)."""
        counts = self.counts()
        ran = counts["done"]
        return {
            "out": self.out, "runner": self.runner, "workers": self.workers,
            "total": len(self.results), **counts,
            "seconds": round(self.seconds, 2),
            "recordings_per_minute": round(60 * ran / self.seconds, 3) if ran and self.seconds
            else None,
            "dataset": self.dataset,
            "recordings": [r.to_json() for r in self.results],
        }


def _settle(job: Job, result: JobResult, first: int) -> JobResult:
    result.attempts = attempts(job) - first
    return result


def run_batch(
    recordings: list[Recording],
    out: Path,
    settings: Settings,
    runner: Runner,
    retries: int = DEFAULT_RETRIES,
    on_result: OnResult | None = None,
) -> BatchReport:
    """Encode `recordings` into `out`; returns the report (also written to out/summary.json)."""
    started = time.perf_counter()
    out = ensure_dir(Path(out).resolve())
    jobs = make_jobs(recordings, out, settings)
    notify = on_result or (lambda result, finished, total: None)
    settled: dict[str, JobResult] = {}  # by folder: copies under other names share a key
    first = {job.folder: attempts(job) for job in jobs}
    todo: list[Job] = []
    for job in jobs:
        done = done_result(job)
        if done is None:
            todo.append(job)
            continue
        done.status, done.attempts = "skipped", 0
        settled[job.folder] = done
        notify(done, len(settled), len(jobs))
    rounds = 0
    last: dict[str, JobResult] = {}
    while todo and rounds < (retries + 1) * _ROUNDS_PER_ATTEMPT:
        rounds += 1
        by_folder = {job.folder: job for job in todo}
        for result in runner.run(todo, settings):
            job = by_folder[result.folder]
            result = _settle(job, result, first[job.folder])
            last[job.folder] = result
            if result.status == "done" or result.attempts > retries:
                settled[job.folder] = result
                notify(result, len(settled), len(jobs))
        todo = [job for job in todo if job.folder not in settled]
    for job in todo:  # out of rounds: report what the last attempt said
        result = last.get(job.folder) or JobResult(
            video=job.video, key=job.key, folder=job.folder, status="failed",
            error="no worker could run it")
        settled[job.folder] = _settle(job, result, first[job.folder])
        notify(settled[job.folder], len(settled), len(jobs))
    report = BatchReport(out=str(out), runner=runner.name, workers=runner.workers,
                         seconds=time.perf_counter() - started,
                         results=[settled[job.folder] for job in jobs])
    report.dataset = str(write_dataset(report.results, out))
    atomic_write_text(out / SUMMARY_FILE, json.dumps(report.to_json(), indent=2) + "\n")
    return report
