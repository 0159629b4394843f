"""Jobs on this machine: a process pool sized to the cores, or this process alone.

Why processes (spawn): MediaPipe, whisper and ONNX Runtime hold the GIL in places and keep
native state that a forked child must not share; each worker loads the models once (the pool's
initializer) and encodes one recording at a time. A worker that dies (killed, out of memory)
breaks a `ProcessPoolExecutor`: every job not finished comes back failed with that reason and
the batch retries them on a fresh pool (a job no worker had started is not charged an attempt).
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool

from ites_agent.batch.jobs import Job, JobResult, run_job, warm_up
from ites_agent.config import Settings

WORKER_DIED = "the worker process died (killed or out of memory) while encoding it"


def default_workers() -> int:
    """One worker per core this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # macOS has no affinity call
        return max(1, os.cpu_count() or 1)


class LocalPool:
    """A spawn-context process pool; models loaded once per worker by its initializer."""

    name = "local"

    def __init__(self, workers: int | None = None) -> None:
        self.workers = workers or default_workers()

    def run(self, jobs: list[Job], settings: Settings) -> Iterator[JobResult]:
        """Submit every job to a fresh pool; yield results as they finish."""
        if not jobs:
            return
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=min(self.workers, len(jobs)), mp_context=context,
                                 initializer=warm_up, initargs=(settings,)) as pool:
            futures = {pool.submit(run_job, job, settings): job for job in jobs}
            for future in as_completed(futures):
                job = futures[future]
                try:
                    yield future.result()
                except BrokenProcessPool:
                    yield JobResult(video=job.video, key=job.key, folder=job.folder,
                                    status="failed", error=WORKER_DIED)


class InProcess:
    """Every job in this process, one after the other (the serial reference, and tests)."""

    name = "serial"
    workers = 1

    def run(self, jobs: list[Job], settings: Settings) -> Iterator[JobResult]:
        """Run the jobs in order in this process."""
        if jobs:
            warm_up(settings)
        for job in jobs:
            yield run_job(job, settings)
