"""Where independent jobs run: in this process, in local worker processes, or as Ray tasks (a local
Ray instance or a cluster). The one pool of pantogym: the sweep's runs, the comparison's cases and
the benchmark's training runs and evaluations all go through :func:`run_jobs` (:func:`map_jobs`
is its list form).

Both backends hand every result to the caller in this process as its job finishes, so that the
caller writes it at once (nothing finished is lost when a later job fails or the driver stops).
A job's function must be a top-level function (worker processes import it by name).

What a Ray worker needs reaches it through Ray, not through a disk it may not share with the driver:

- the job itself (its arguments: the sweep's configs travel as objects in them);
- ``shared`` inputs, each built once per key by a Ray task and kept in the object store (the
  sweep's catenary model files);
- ``files``: files on the driver's disk that jobs read by path (trained policies, benchmark runs),
  and the driver's ``$PANTOGYM_CONFIG_DIR`` (configs by name that are not in the installed
  package). They are packed once into the object store; before its job a task checks each at the
  driver's own path on its node: identical files are used as they are (the driver's machine, a
  shared file system, or an image with the same installed package); missing ones are written
  there first; a file that exists there with other content stops the task with a message, never
  overwritten. A task runs in the driver's working directory where its node has that folder (so a
  relative path means what it means on the driver). Jobs and results thus name the same paths as
  on the local backend.

What a job writes must come back in its result for the driver to write (see
:func:`pantogym.benchmark.runner.train_runs`). Not shipped: the catenary model cache
(``$PANTOGYM_CACHE_DIR`` or ``~/.cache/pantogym``) is each machine's own; a job that finds no model
there builds it (the cache writes atomically, so tasks of one node racing on it are safe).
"""

from __future__ import annotations

import contextlib
import hashlib
import multiprocessing
import os
import socket
from collections.abc import Callable, Hashable, Iterable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .package_data import missing_extra

__all__ = ["BACKENDS", "DriverFiles", "check_backend", "map_jobs", "read_tree", "run_jobs", "write_tree"]

BACKENDS = ("local", "ray")
CONFIG_DIR_ENV = "PANTOGYM_CONFIG_DIR"
# what a run directory holds that no job reads: the checkpoints along the way and TensorBoard logs
NOT_READ = ("checkpoints", "tb")


def check_backend(backend: str, workers: int, address: str | None, max_retries: int, *, caller: str) -> None:
    """Refuse a bad backend argument with a message that names ``caller`` and the argument."""
    if backend not in BACKENDS:
        raise ValueError(f"{caller}: backend: must be one of {list(BACKENDS)}, got {backend!r}")
    for name, value, minimum in (("workers", workers, 1), ("max_retries", max_retries, 0)):
        if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
            raise ValueError(f"{caller}: {name}: expected an integer >= {minimum}, got {value!r}")
    if address is not None and backend != "ray":
        raise ValueError(f"{caller}: address {address!r} is for the Ray backend (backend='ray')")


def read_tree(root: str | os.PathLike[str], exclude: Sequence[str] = ()) -> dict[str, bytes]:
    """Every file under ``root`` (a file: itself, under its own name), by its path relative to
    ``root`` (POSIX form); folders named in ``exclude`` are left out at any depth."""
    root = Path(root)
    if root.is_file():
        return {root.name: root.read_bytes()}
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: no such file or folder to send to the workers")
    files = {}
    for path in sorted(root.rglob("*")):
        relative = path.relative_to(root)
        if path.is_file() and not set(relative.parts[:-1]) & set(exclude):
            files[relative.as_posix()] = path.read_bytes()
    return files


def _write_atomically(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(f".{path.name}.{os.getpid()}.partial")
    partial.write_bytes(data)
    os.replace(partial, path)


def write_tree(root: str | os.PathLike[str], files: dict[str, bytes], *, last: Sequence[str] = ()) -> None:
    """Write ``files`` (as :func:`read_tree` gives them) under ``root``, each atomically, those named
    in ``last`` after the others (a file that marks the folder complete, such as a run's summary)."""
    root = Path(root)
    for name in sorted(files, key=lambda n: n in last):
        _write_atomically(root / name, files[name])


@dataclass(frozen=True)
class DriverFiles:
    """What a Ray task takes from the driver's disk (see the module docstring): files by their
    absolute path there (``trees``: folder -> relative name -> bytes), the driver's
    ``$PANTOGYM_CONFIG_DIR`` (``config_dir``, set for each task) and its working directory
    (``working_dir``, each task's where it exists on the node: relative paths in a job mean there
    what they mean on the driver; None: Ray's, e.g. a ``runtime_env`` working_dir)."""

    trees: dict[str, dict[str, bytes]] = field(default_factory=dict)
    config_dir: str | None = None
    working_dir: str | None = None
    digest: str = ""  # of paths and contents: a worker process checks the same files once

    @classmethod
    def pack(
        cls, paths: Iterable[str | os.PathLike[str]], exclude: Sequence[str] = NOT_READ, *, working_dir: str | None = None
    ) -> DriverFiles:  # fmt: skip
        config_dir = os.environ.get(CONFIG_DIR_ENV)
        roots = [Path(p).absolute() for p in paths]
        if config_dir:
            roots.append(Path(config_dir).absolute())
        trees: dict[str, dict[str, bytes]] = {}
        for root in dict.fromkeys(roots):
            trees.setdefault(str(root.parent if root.is_file() else root), {}).update(read_tree(root, exclude))
        h = hashlib.sha256()
        for root in sorted(trees):
            for name in sorted(trees[root]):
                h.update(f"{root}/{name}\0".encode() + hashlib.sha256(trees[root][name]).digest())
        return cls(trees, str(Path(config_dir).absolute()) if config_dir else None, working_dir, h.hexdigest())

    def ensure(self) -> None:
        """Make every file present at its driver path on this node: write the missing ones, check the
        others (a file there with other content is an error: it is never overwritten)."""
        for root, files in self.trees.items():
            for name, data in files.items():
                path = Path(root) / name
                if not path.exists():
                    try:
                        _write_atomically(path, data)
                    except OSError as exc:
                        raise OSError(f"{path}: cannot put the driver's file at its path on {socket.gethostname()} ({exc})") from exc
                elif path.read_bytes() != data:
                    raise FileExistsError(
                        f"{path} on {socket.gethostname()} differs from the driver's file of that path; the job would read another "
                        "file than the driver's: remove it there, or run the job where the paths agree"
                    )

    @contextlib.contextmanager
    def applied(self) -> Iterator[None]:
        """The block with the config dir set and in the driver's working directory where this node
        has it (a Ray worker process runs one task at a time: both are restored after)."""
        if self.digest not in _ENSURED:
            self.ensure()
            _ENSURED.add(self.digest)
        before_dir, before_config = os.getcwd(), os.environ.get(CONFIG_DIR_ENV)
        if self.config_dir is not None:
            os.environ[CONFIG_DIR_ENV] = self.config_dir
        if self.working_dir is not None and os.path.isdir(self.working_dir):
            os.chdir(self.working_dir)
        try:
            yield
        finally:
            os.chdir(before_dir)
            if self.config_dir is not None:
                if before_config is None:
                    del os.environ[CONFIG_DIR_ENV]
                else:
                    os.environ[CONFIG_DIR_ENV] = before_config


_ENSURED: set[str] = set()  # the DriverFiles digests this worker process has checked already


def _ray_call(function: Callable[..., Any], job: Any, files: DriverFiles, *shared: Any) -> Any:
    """A Ray task: the driver's files, config dir and working directory in place on this node, then the job."""
    with files.applied():
        return function(job, *shared)


OnResult = Callable[[int, Any], None]
SharedInput = Callable[[Any], tuple[Hashable, Callable[..., Any], tuple]]


def run_jobs(
    function: Callable[..., Any],
    jobs: Sequence[Any],
    on_result: OnResult,
    *,
    backend: str = "local",
    workers: int = 1,
    address: str | None = None,
    runtime_env: dict | None = None,
    max_retries: int = 3,
    start_order: Sequence[int] | None = None,
    files: Iterable[str | os.PathLike[str]] = (),
    shared: SharedInput | None = None,
    worker_died: Callable[[Any, str], Any] | None = None,
) -> None:
    """Call ``on_result(index, function(job))`` in this process for every job, as each finishes.

    Args:
        function: a top-level function of one job (with ``shared``, of the job and its shared input).
        jobs: the jobs, picklable.
        on_result: called with the job's index and its result; an exception from it stops the pool.
        backend: ``"local"``: ``workers`` processes on this machine (in this process for one); a
            worker that dies (killed, out of memory) breaks the whole pool without saying which job
            killed it, so the jobs not done go to a new pool, at most ``max_retries`` times.
            ``"ray"``: one task (one CPU) per job, each retried up to ``max_retries`` times after its
            worker died.
        workers: local processes, or the CPUs of the local Ray instance started when ``address`` is
            None and this process is not connected to Ray yet.
        address: the Ray cluster to join (``"auto"``: the one ``ray start`` began on this machine,
            ``"HOST:6379"``, ``"ray://HOST:10001"``); a process already connected to Ray is used as it is.
        runtime_env: Ray's runtime environment of every task (e.g. ``{"pip": ["pantogym"]}``).
        max_retries: see ``backend``.
        start_order: the order in which the jobs are started (the longest first); default: theirs.
        files: (Ray) files and folders of the driver's disk the jobs read by path (see the module
            docstring). The local workers share this machine's disk: nothing is sent.
        shared: (Ray) ``shared(job) -> (key, build, args)``: ``build(*args)`` runs once per key as a
            Ray task and its result, kept in the object store, is the second argument of each job of
            that key. Locally ``function(job)`` runs alone (the workers share this machine's disk).
        worker_died: (Ray) ``worker_died(job, message) -> result`` for a job whose worker died on
            every attempt: its return stands for the job's result. None: that raises.

    An exception from a job or from ``on_result`` stops the pool and is raised here: the jobs not
    finished are dropped (Ray's cancelled; a local worker busy with one is not waited for).
    """
    check_backend(backend, workers, address, max_retries, caller="run_jobs")
    order = list(range(len(jobs))) if start_order is None else list(start_order)
    if sorted(order) != list(range(len(jobs))):
        raise ValueError(f"start_order must hold each index of the {len(jobs)} jobs once; got {len(order)} indices, not those")
    if backend == "local":
        _run_local(function, jobs, on_result, workers, max_retries, order)
    else:
        _run_ray(function, jobs, on_result, workers, address, runtime_env, max_retries, order, files, shared, worker_died)


def map_jobs(
    function: Callable[[Any], Any], jobs: Sequence[Any], workers: int = 1, *, progress: Callable[[Any], None] | None = None,
    start_order: Sequence[int] | None = None, backend: str = "local", address: str | None = None, runtime_env: dict | None = None,
    max_retries: int = 3, files: Iterable[str | os.PathLike[str]] = (),
) -> list[Any]:  # fmt: skip
    """``[function(job) for job in jobs]`` through :func:`run_jobs` (the same arguments), in the
    jobs' order; ``progress`` is called with each result as its job finishes."""
    done: dict[int, Any] = {}

    def collect(index: int, result: Any) -> None:
        done[index] = result
        if progress is not None:
            progress(result)

    run_jobs(function, jobs, collect, backend=backend, workers=workers, address=address, runtime_env=runtime_env,
             max_retries=max_retries, start_order=start_order, files=files)  # fmt: skip
    return [done[i] for i in range(len(jobs))]


def _run_local(function: Callable[[Any], Any], jobs: Sequence[Any], on_result: OnResult, workers: int, max_retries: int,
               order: list[int]) -> None:  # fmt: skip
    if workers <= 1:
        for i in order:
            on_result(i, function(jobs[i]))
        return
    pending = dict.fromkeys(order)  # in start order; a dict: a sweep's thousands of jobs leave it one by one
    context = multiprocessing.get_context("spawn")  # numba's threading layer is not safe across fork
    breakdowns = 0
    while pending:
        pool = ProcessPoolExecutor(max_workers=min(workers, len(pending)), mp_context=context)
        try:
            futures = {pool.submit(function, jobs[i]): i for i in pending}
            for future in as_completed(futures):
                result = future.result()
                del pending[futures[future]]
                on_result(futures[future], result)
        except BrokenProcessPool:
            breakdowns += 1
            if breakdowns > max_retries:
                raise RuntimeError(
                    f"a worker process died {breakdowns} times (max_retries = {max_retries}); {len(pending)} of {len(jobs)} jobs are "
                    "not done (the finished ones were handed over as they finished)"
                ) from None
        finally:
            # on a stop (an exception from a job or on_result, Ctrl-C) queued jobs are dropped, not waited for
            pool.shutdown(wait=False, cancel_futures=True)


@contextlib.contextmanager
def _ray_connection(workers: int, address: str | None) -> Iterator[Any]:
    """The ``ray`` module, connected: to the instance this process is connected to already, to
    ``address``, or to a local instance of ``workers`` CPUs started here (shut down at the end,
    as is a connection made here)."""
    try:
        import ray
    except ModuleNotFoundError as exc:
        raise (missing_extra(exc, "the Ray backend") or exc) from exc
    started = not ray.is_initialized()
    if not started and address is not None:
        raise ValueError(f"address {address!r}: this process is already connected to Ray, which is used; leave address unset")
    if started:
        if address is None:
            ray.init(address="local", num_cpus=workers, include_dashboard=False)
        else:
            ray.init(address=address)
    try:
        yield ray
    finally:
        if started:
            ray.shutdown()


def _run_ray(
    function: Callable[..., Any], jobs: Sequence[Any], on_result: OnResult, workers: int, address: str | None,
    runtime_env: dict | None, max_retries: int, order: list[int], files: Iterable[str | os.PathLike[str]],
    shared: SharedInput | None, worker_died: Callable[[Any, str], Any] | None,
) -> None:  # fmt: skip
    # read before Ray starts: a missing file fails at once; a runtime_env's working_dir is the user's choice of one
    working_dir = None if (runtime_env or {}).get("working_dir") else os.getcwd()
    packed = DriverFiles.pack(files, working_dir=working_dir)
    with _ray_connection(workers, address) as ray:
        options: dict[str, Any] = {"num_cpus": 1, "max_retries": max_retries}
        if runtime_env:
            options["runtime_env"] = runtime_env
        remote_call = ray.remote(_ray_call).options(**options)
        files_ref = ray.put(packed)
        built: dict[Hashable, Any] = {}
        running: dict[Any, int] = {}
        died = (ray.exceptions.WorkerCrashedError, ray.exceptions.OutOfMemoryError, ray.exceptions.NodeDiedError)
        try:
            for i in order:
                extra = ()
                if shared is not None:
                    key, build, args = shared(jobs[i])
                    if key not in built:
                        built[key] = ray.remote(build).options(**options).remote(*args)
                    extra = (built[key],)
                running[remote_call.remote(function, jobs[i], files_ref, *extra)] = i
            while running:
                ready, _ = ray.wait(list(running), num_returns=min(len(running), 64), timeout=1.0)
                for ref in ready:
                    i = running.pop(ref)
                    try:
                        result = ray.get(ref)
                    except died as exc:
                        if worker_died is None:
                            raise RuntimeError(f"job {i}: its worker died on each of {1 + max_retries} attempts ({exc})") from exc
                        result = worker_died(jobs[i], f"{type(exc).__name__}: its worker died on each of {1 + max_retries} attempts")
                    on_result(i, result)
        finally:
            for ref in running:  # a stop: the jobs not done are cancelled, the done ones were handed over
                ray.cancel(ref)
