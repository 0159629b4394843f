"""Where a batch's jobs run: one small interface, engines found by name.

Why an interface: the batch's bookkeeping (skip what is done, retry what failed, report) is
the same whether the jobs run on this machine's cores or on a Ray cluster; a runner only takes
jobs and hands back one result per job that came back. A job a runner lost (its worker died)
comes back as a failed result naming that, or not at all; the batch retries it either way.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Protocol

from ites_agent.batch.jobs import Job, JobResult
from ites_agent.config import Settings
from ites_agent.errors import ItesError


class Runner(Protocol):
    """Runs jobs somewhere; yields their results as they finish, in any order."""

    name: str
    workers: int

    def run(self, jobs: list[Job], settings: Settings) -> Iterator[JobResult]:
        """Run `jobs`; yield one result per job that came back, as they finish."""
        ...


def _local(workers: int | None, address: str | None) -> Runner:
    from ites_agent.batch.local import LocalPool

    return LocalPool(workers)


def _ray(workers: int | None, address: str | None) -> Runner:
    from ites_agent.batch.ray_cluster import RayRunner

    return RayRunner(workers, address)


def _serial(workers: int | None, address: str | None) -> Runner:
    from ites_agent.batch.local import InProcess

    return InProcess()


#: name -> factory(workers, address)
RUNNERS: dict[str, Callable[[int | None, str | None], Runner]] = {
    "local": _local,
    "ray": _ray,
    "serial": _serial,
}


def make_runner(name: str, workers: int | None = None, address: str | None = None) -> Runner:
    """The runner called `name` (local, ray, serial)."""
    try:
        factory = RUNNERS[name]
    except KeyError:
        raise ItesError(f"unknown batch runner {name!r} (one of {', '.join(RUNNERS)})") from None
    return factory(workers, address)
