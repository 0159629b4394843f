"""Encoding many recordings at once: `ites batch INPUTS... --out DIR`.

The rooms: `inputs` (which recordings), `jobs` (a recording's key, folder and encoding it in a
worker, through the same public encode path as `ites encode --yes`), `runners` (where jobs run:
`local` process pool, `ray` cluster, `serial`), `run` (skip, retry, summarize), `dataset` (the
Parquet table of every step), `report` (progress bar and table on stderr).
"""

from ites_agent.batch.inputs import Recording, expand_inputs
from ites_agent.batch.run import BatchReport, run_batch
from ites_agent.batch.runners import make_runner

__all__ = ["BatchReport", "Recording", "expand_inputs", "make_runner", "run_batch"]
