"""Jobs on a Ray cluster: Ray Data streams the jobs through a pool of encoder actors.

Why Ray Data and actors: an actor is a worker process that loads whisper, MediaPipe and the
task recognizer once (its constructor) and then encodes recording after recording; Ray Data's
streaming executor hands rows to the actors as they free up and holds back when the object
store fills (memory backpressure), and each actor reserves `WORKER_MEMORY` so the scheduler
never packs more encoders on a node than its memory holds. An actor that dies is restarted by
Ray and the recording it held is run again (`max_task_retries`); a recording that fails on its
own (bad media) comes back as a failed row and the batch retries it. No scheduler of ours.

One step per recording, not one per stage: the encode path already runs a recording's
perception beside its speech (stage 2's hands and poses are found while whisper transcribes),
and it is one public function (`pipeline.encode.encode_recording`) that `ites encode` shares;
cutting it into Ray stages would need a second copy of it and would ship each recording's
frames and clips between nodes instead of reading them where they lie.

On one machine `ray.init()` starts a local cluster with the cores given (`--workers`); with an
address (`--ray ray://head:10001`, `--ray auto`) it joins a running cluster, whose nodes must
have this package installed and see `--out` and the recordings at the same paths (a shared
file system), since an actor reads the recording and writes the session where it runs.
"""

from __future__ import annotations

import json
import logging
import warnings
from collections.abc import Iterator
from dataclasses import asdict
from typing import Any

from ites_agent.batch.jobs import Job, JobResult, one_line, run_job, warm_up
from ites_agent.config import Settings

log = logging.getLogger(__name__)

#: Heap memory an encoder actor reserves: whisper base, MediaPipe hands and pose, MiniLM and a
#: recording's frames (peak RSS 1.8 GiB encoding the 33 s place demonstration, 640x360).
WORKER_MEMORY = 2.5 * 1024**3
#: Times Ray runs a recording again whose actor died under it (within one round).
CRASH_RETRIES = 2


class EncoderActor:
    """One Ray worker: models loaded in the constructor, then one recording per call."""

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        warm_up(settings)

    def __call__(self, row: dict[str, Any]) -> dict[str, Any]:
        """Encode the row's job; the result goes back as JSON text."""
        job = Job(**json.loads(row["job"]))
        return {"result": json.dumps(run_job(job, self.settings).to_json())}


class RayRunner:
    """Ray Data `map` over the jobs with a fixed pool of `EncoderActor`s."""

    name = "ray"

    def __init__(self, workers: int | None = None, address: str | None = None) -> None:
        self.address = address
        self._workers = workers

    @property
    def workers(self) -> int:
        """Actors in the pool: as asked, else one per CPU of the cluster."""
        if self._workers:
            return self._workers
        import ray  # deferred: importing ray takes seconds and only --ray needs it

        self._connect()
        return max(1, int(ray.cluster_resources().get("CPU", 1)))

    def _connect(self) -> None:
        import ray  # deferred: see above

        if ray.is_initialized():
            return
        quiet = {"log_to_driver": False, "logging_level": logging.WARNING}  # stderr is ours
        if self.address:
            ray.init(address=self.address, **quiet)
        else:
            ray.init(num_cpus=self._workers or None, **quiet)
        logging.getLogger("ray.data").setLevel(logging.WARNING)

    def run(self, jobs: list[Job], settings: Settings) -> Iterator[JobResult]:
        """Stream the jobs through the actor pool; yield results as rows come back."""
        if not jobs:
            return
        import ray  # deferred: see above
        import ray.data  # deferred: as ray

        self._connect()
        context = ray.data.DataContext.get_current()
        context.enable_progress_bars = False  # our own bar is on stderr
        context.execution_options.preserve_order = False
        size = min(self.workers, len(jobs))
        rows = [{"job": json.dumps(asdict(job))} for job in jobs]
        with warnings.catch_warnings():
            # max_restarts/max_task_retries have no named parameter in map() yet; Ray warns
            # that its remote-args passthrough will change in 2.64
            warnings.simplefilter("ignore", DeprecationWarning)
            dataset = ray.data.from_items(rows, override_num_blocks=len(rows)).map(
                EncoderActor,
                fn_constructor_args=(settings,),
                compute=ray.data.ActorPoolStrategy(size=size),
                num_cpus=1,
                memory=WORKER_MEMORY,
                max_restarts=-1,  # a dead actor is replaced
                max_task_retries=CRASH_RETRIES,  # and the recording it held is run again
            )
        returned: set[str] = set()
        try:
            for row in dataset.iter_rows():
                result = JobResult.from_json(json.loads(row["result"]))
                returned.add(result.folder)
                yield result
        except Exception as exc:  # noqa: BLE001 - the cluster lost them; the batch retries
            line = f"the Ray run stopped: {one_line(exc)}"
            log.warning(line)
            for job in jobs:
                if job.folder not in returned:
                    yield JobResult(video=job.video, key=job.key, folder=job.folder,
                                    status="failed", error=line)
