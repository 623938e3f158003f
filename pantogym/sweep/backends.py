"""Where a sweep's runs execute: local worker processes, or Ray (a local instance or a cluster).

Both hand every record to the driver as its run finishes (``on_record``), in the order runs finish;
the driver writes it to the run log at once. Both run the same :func:`~pantogym.sweep.run.run_job`,
so both give the same records (the simulator is deterministic), wall times aside.

The local pool is written here rather than taken from :func:`pantogym.comparison.map_jobs`, which
returns results in the jobs' order once all are done (a run finished early would wait for the slow
ones before being written) and cannot restart a pool that lost a worker.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from ..config import config_hash
from ..package_data import missing_extra
from .run import Job, build_basis, error_record, run_job

__all__ = ["BACKENDS", "run_local", "run_ray"]

BACKENDS = ("local", "ray")
OnRecord = Callable[[dict[str, Any]], None]


def run_local(jobs: Sequence[Job], on_record: OnRecord, *, workers: int, max_retries: int) -> None:
    """Run ``jobs`` in ``workers`` processes (in this process with one). A worker that dies (killed,
    out of memory) breaks the whole pool and fails every run in flight without saying which one killed
    it: the runs not done go to a new pool, at most ``max_retries`` times. The workers share this
    machine's disk, so the model cache serves them all (a catenary is built by the first runs on it, then loaded)."""
    if workers <= 1:
        for job in jobs:
            on_record(run_job(job))
        return
    pending = {job.run_id: job for job in jobs}
    context = multiprocessing.get_context("spawn")  # numba's threading layer is not safe across fork
    breakdowns = 0
    while pending:
        pool = ProcessPoolExecutor(max_workers=min(workers, len(pending)), mp_context=context)
        try:
            futures = {pool.submit(run_job, job): run_id for run_id, job in pending.items()}
            for future in as_completed(futures):
                record = future.result()
                del pending[futures[future]]
                on_record(record)
        except BrokenProcessPool:
            breakdowns += 1
            if breakdowns > max_retries:
                raise RuntimeError(
                    f"a worker process died {breakdowns} times (max_retries = {max_retries}); {len(pending)} runs are not done "
                    f"(the finished ones are in the run log: run the sweep again to resume)"
                ) from None
        finally:
            # on a stop (an exception from on_record, Ctrl-C) queued runs are dropped, not waited for
            pool.shutdown(wait=False, cancel_futures=True)


def run_ray(
    jobs: Sequence[Job], on_record: OnRecord, *, workers: int, max_retries: int, address: str | None, runtime_env: dict | None
) -> None:
    """Run ``jobs`` as Ray tasks: on a local instance of ``workers`` CPUs started here (``address``
    None), on the cluster at ``address`` (``"auto"``: the one ``ray start`` began on this machine), or
    on the instance this process is already connected to. A task whose worker dies is retried up to
    ``max_retries`` times; one whose worker dies on every attempt becomes an error row.

    What a worker needs reaches it through Ray, not through a disk it may not share with the driver:
    the configs travel inside each task's arguments, and each distinct catenary's model files
    (the FE model and, for the modal model, its reduction; ``cache_dir()`` is a folder on each
    machine's own disk) are built once per sweep by a Ray task, kept in the object store, and given
    to the runs on that catenary, which put them into their node's cache before simulating.
    ``runtime_env`` (e.g. ``{"pip": ["pantogym"]}`` or ``{"env_vars": {...}}``) applies to every task.
    """
    try:
        import ray
    except ModuleNotFoundError as exc:
        raise (missing_extra(exc, "pantogym sweep --backend ray") or exc) from exc
    started = not ray.is_initialized()
    if not started and address is not None:
        raise ValueError(f"address {address!r}: this process is already connected to Ray, which the sweep uses; leave address unset")
    if started:
        if address is None:
            ray.init(address="local", num_cpus=workers, include_dashboard=False)
        else:
            ray.init(address=address)
    options: dict[str, Any] = {"num_cpus": 1, "max_retries": max_retries}
    if runtime_env:
        options["runtime_env"] = runtime_env
    remote_basis = ray.remote(build_basis).options(**options)
    remote_run = ray.remote(run_job).options(**options)
    bases: dict[tuple[str, str], Any] = {}
    running: dict[Any, Job] = {}
    try:
        for job in jobs:
            key = (config_hash(job.catenary), job.model)
            if key not in bases:
                bases[key] = remote_basis.remote(job.catenary, job.model)
            running[remote_run.remote(job, bases[key])] = job
        while running:
            ready, _ = ray.wait(list(running), num_returns=min(len(running), 64), timeout=1.0)
            for ref in ready:
                job = running.pop(ref)
                try:
                    record = ray.get(ref)
                except (ray.exceptions.WorkerCrashedError, ray.exceptions.OutOfMemoryError) as exc:
                    record = error_record(
                        job.run_id, job.parameters, f"{type(exc).__name__}: its worker died on each of {1 + max_retries} attempts"
                    )
                on_record(record)
    finally:
        for ref in running:  # a stop: the runs not done are cancelled, the done ones are written
            ray.cancel(ref)
        if started:
            ray.shutdown()
