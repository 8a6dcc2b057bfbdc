"""A campaign: fault classes x scenarios x seeds, run on a local process pool.

Each worker process loads the segmentation model once; the pool is replaced after a
few runs per worker (a long-lived worker's memory grows run after run). Results come back sorted
by (class, scenario, seed) whatever order the workers finished in, so the same
campaign gives the same records. A run that raises is recorded as ``crashed`` with
its error, not lost.
"""

from __future__ import annotations

import multiprocessing
import os
import traceback
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from station.faults.library import FAULTS, fault_class

#: Runs per worker process before the pool is replaced.
RUNS_PER_WORKER = 6
OUTCOMES = (
    "unsafe",
    "stuck",
    "crashed",
    "not_triggered",
    "completed",
    "completed_after_resume",
    "aborted_cleanly",
)


@dataclass(frozen=True)
class Job:
    fault: str
    scenario: str
    seed: int


def plan_jobs(classes: Iterable[str], scenarios: str, seeds: Iterable[int]) -> list[Job]:
    """The campaign's runs. ``scenarios``: ``default`` (each class's first), ``all`` (every
    one it applies to) or a comma list (those the class applies to)."""
    seeds = list(seeds)
    jobs = []
    for name in classes:
        fc = fault_class(name)
        if scenarios == "default":
            names = [fc.scenarios[0]]
        elif scenarios == "all":
            names = list(fc.scenarios)
        else:
            names = [s for s in scenarios.split(",") if s in fc.scenarios]
        jobs += [Job(name, s, seed) for s in names for seed in seeds]
    return jobs


_PERCEIVER: Any = None


def _worker_start() -> None:
    """Native libraries print to fd 1 (PyBullet's b3Warning): a worker's stdout goes to
    stderr, so the parent's stdout stays one JSON object under ``--json``."""
    os.dup2(2, 1)


def _worker_run(job: Job, max_s: float, log_dir: str | None) -> dict[str, Any]:
    from perception.perceive import Perceiver
    from station.faults.measure import run_fault

    global _PERCEIVER  # noqa: PLW0603 - one model per worker process
    if _PERCEIVER is None:
        _PERCEIVER = Perceiver()
    log = None if log_dir is None else Path(log_dir) / f"{job.fault}-{job.scenario}-{job.seed}.mcap"
    try:
        return run_fault(
            FAULTS[job.fault], job.scenario, job.seed, perceiver=_PERCEIVER, max_s=max_s, log=log
        )
    except Exception as e:  # noqa: BLE001 - a crashed run is a finding, recorded with its error
        last = traceback.extract_tb(e.__traceback__)[-1]
        written = [] if log is None else sorted(log.parent.glob(f"{log.stem}-*.mcap"))
        return {
            "class": job.fault,
            "scenario": job.scenario,
            "seed": job.seed,
            "outcome": "crashed",
            "unsafe_reasons": [],
            "reason": f"{type(e).__name__}: {e}",
            "where": f"{last.filename}:{last.lineno} in {last.name}",
            # What the run logged before it crashed: readable, if cut short.
            "log": str(written[0]) if written else None,
        }


Backend = Literal["local", "ray"]
BACKENDS: tuple[Backend, ...] = ("local", "ray")


class CampaignError(ValueError):
    """The campaign's settings cannot run: no Ray, no cluster at the address."""


def run_campaign(
    jobs: list[Job],
    *,
    workers: int = 2,
    max_s: float = 300.0,
    log_dir: Path | None = None,
    on_done: Callable[[dict[str, Any]], None] | None = None,
    backend: Backend = "local",
    address: str | None = None,
) -> list[dict[str, Any]]:
    """Run every job on ``workers`` workers; the records in job order.

    ``backend``: ``local`` (a process pool on this machine) or ``ray``: a local Ray
    cluster started for the campaign, or the cluster at ``address`` (every node with
    this project installed at the same commit; ``log_dir`` is then a path on the
    nodes). Both give the same records for the same jobs.
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend {backend!r} is unknown (allowed: {', '.join(BACKENDS)})")
    if log_dir is not None:
        log_dir.mkdir(parents=True, exist_ok=True)
    logs = None if log_dir is None else str(log_dir)
    records: dict[Job, dict[str, Any]] = {}

    def done(rec: dict[str, Any]) -> None:
        records[Job(rec["class"], rec["scenario"], rec["seed"])] = rec
        if on_done is not None:
            on_done(rec)

    n = max(1, min(workers, len(jobs) or 1))
    # Fresh workers per batch of about RUNS_PER_WORKER runs per worker (a long-lived
    # worker's memory grows), not the pool's max_tasks_per_child: on Python 3.11 a
    # pool replacing its workers could hang with no worker left (seen here, 18
    # minutes into a campaign).
    batches = [jobs[i : i + n * RUNS_PER_WORKER] for i in range(0, len(jobs), n * RUNS_PER_WORKER)]
    if backend == "ray":
        _run_on_ray(batches, n, max_s, logs, done, address=address)
    else:
        _run_locally(batches, n, max_s, logs, done)
    return [records[j] for j in jobs]


def _run_locally(
    batches: list[list[Job]],
    n: int,
    max_s: float,
    logs: str | None,
    done: Callable[[dict[str, Any]], None],
) -> None:
    for todo in batches:
        with ProcessPoolExecutor(
            max_workers=n,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_worker_start,
        ) as pool:
            futures = [pool.submit(_worker_run, job, max_s, logs) for job in todo]
            for fut in as_completed(futures):
                done(fut.result())


class _RayWorker:
    """One campaign worker as a Ray actor: its own process, model loaded once."""

    def __init__(self) -> None:
        _worker_start()

    def run(self, job: Job, max_s: float, logs: str | None) -> dict[str, Any]:
        return _worker_run(job, max_s, logs)


def _run_on_ray(
    batches: list[list[Job]],
    n: int,
    max_s: float,
    logs: str | None,
    done: Callable[[dict[str, Any]], None],
    *,
    address: str | None,
) -> None:
    try:
        import ray
        from ray.util import ActorPool
    except ImportError as e:  # pragma: no cover - ray is a locked dependency
        raise CampaignError("the ray backend needs the ray package: run make setup") from e
    started = not ray.is_initialized()
    if started:
        quiet: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
        try:
            if address is None:
                ray.init(num_cpus=n, **quiet)
            else:
                ray.init(address=address, **quiet)
        except (ConnectionError, RuntimeError, ValueError) as e:
            raise CampaignError(
                f"cannot start or join a Ray cluster ({address or 'local'}): {e}"
            ) from e
    try:
        actor: Any = ray.remote(num_cpus=1)(_RayWorker)
        for todo in batches:
            workers = [actor.remote() for _ in range(min(n, len(todo)))]
            pool = ActorPool(workers)
            for rec in pool.map_unordered(lambda w, job: w.run.remote(job, max_s, logs), todo):
                done(rec)
            for w in workers:
                ray.kill(w)
    finally:
        if started:
            ray.shutdown()


def summarize(records: list[dict[str, Any]]) -> dict[str, Any]:
    """Per class: runs by outcome, the worst stop, motions before a resume, the bad runs."""
    out: dict[str, Any] = {}
    for name in dict.fromkeys(r["class"] for r in records):
        rs = [r for r in records if r["class"] == name]
        stops = [r["stop"]["ticks"] for r in rs if r.get("stop")]
        out[name] = {
            "runs": len(rs),
            "outcomes": {o: n for o in OUTCOMES if (n := sum(r["outcome"] == o for r in rs))},
            "max_ticks_to_stop": max(stops, default=None),
            "motions_after_detection": sum(r.get("motions_after_detection", 0) for r in rs),
            "bad": [
                {
                    "scenario": r["scenario"],
                    "seed": r["seed"],
                    "outcome": r["outcome"],
                    "why": r["unsafe_reasons"] or [r.get("reason")],
                    "log": r.get("log"),
                }
                for r in rs
                if r["outcome"] in ("unsafe", "stuck", "crashed")
            ],
        }
    return out
