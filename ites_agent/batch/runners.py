"""Where a batch's jobs run: one small interface, engines found by name.

Why an interface: the batch's bookkeeping (skip what is done, retry what failed, report) is
the same whether the jobs run on this machine's cores or on a Ray cluster; a runner only takes
jobs and hands back one result per job that came back. A job a runner lost (its worker died)
comes back as a failed result naming that, or not at all; the batch retries it either way.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator
from typing import Protocol

from ites_agent.batch.jobs import Job, JobResult
from ites_agent.batch.local import InProcess, LocalPool
from ites_agent.batch.ray_cluster import RayRunner  # imports Ray only when a runner starts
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
    return LocalPool(workers)


def _ray(workers: int | None, address: str | None) -> Runner:
    return RayRunner(workers, address)


def _serial(workers: int | None, address: str | None) -> Runner:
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


RAY_FLAG = "--ray"
#: A bare `--ray` means a local cluster; this is the value the command line then carries.
LOCAL_CLUSTER = "local"
_ADDRESS = re.compile(r"^(auto|local|[a-z][a-z0-9+.-]*://\S+|[\w.-]+:\d+)$")


def normalize_ray_flag(args: list[str]) -> list[str]:
    """`--ray` with an optional address: `--ray` alone (last, or before an option or an input
    that is no address) becomes `--ray=local`. Why here: the command-line parser has no
    options whose value may be left out, and the rule that tells an address (auto,
    ray://host:10001, host:6379) from a recording's name belongs with the runners."""
    out = list(args)
    for i, arg in enumerate(out):
        if arg != RAY_FLAG:
            continue
        following = out[i + 1] if i + 1 < len(out) else None
        if following is None or not _ADDRESS.match(following):
            out[i] = f"{RAY_FLAG}={LOCAL_CLUSTER}"
    return out
