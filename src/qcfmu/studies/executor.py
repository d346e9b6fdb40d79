"""Running many independent tasks: in-process, on a process pool, or on Dask.

A :class:`Pool` runs the batches of one run; :meth:`Pool.map` takes a
picklable function and a list of tasks and yields ``(task, result)`` as each
finishes, whatever the backend (:func:`execute`: one batch on a pool of its
own):

- ``workers == 1`` and no scheduler: in this process, in order.
- ``workers > 1``: a :class:`concurrent.futures.ProcessPoolExecutor` whose
  workers are started with the ``forkserver`` method (``spawn`` where there is
  none; never ``fork``: a worker must not inherit FMU libraries a parent has
  loaded).  Each worker runs ``initializer`` once, e.g. to load the FMUs; the
  pool serves every batch of the run.
- ``scheduler``: ``"local"`` starts a :class:`dask.distributed.LocalCluster`
  of ``workers`` single-threaded processes; anything else is the address of
  an existing Dask scheduler.  Tasks for which ``local(task)`` is true are
  run in this process, in a background thread, instead (e.g. one that writes
  files on this machine).

Every backend runs the tasks with single-threaded BLAS
(:func:`single_threaded_blas`; the parallelism is across processes).

The function should catch its own errors and return them as data: an
exception escaping it stops the run.  If a worker process dies, the tasks
that were under way in its pool are rerun one at a time on a pool of their
own and the others resubmitted; a task whose worker dies more than
``MAX_POOL_RESTARTS`` times running it alone is yielded as
``(task, WorkerDied(...))``.  A pool that cannot start its workers (the
forkserver died: ``EOFError``, ``BrokenPipeError`` or another ``OSError`` from
``submit``) is replaced by a new one; after ``MAX_POOL_RESTARTS`` such
restarts in a row, or when workers keep dying before any task has finished
(a crash at start-up), :class:`PoolFailed` (a RuntimeError) is raised; what
finished has been yielded already.  On
KeyboardInterrupt the workers are stopped and the interrupt re-raised; what
finished has been yielded already.  A worker whose parent dies (killed with
SIGKILL) exits by itself.
"""

from __future__ import annotations

import concurrent.futures as cf
import concurrent.futures.process  # noqa: F401  (cf.process.BrokenProcessPool)
import contextlib
import ctypes
import itertools
import multiprocessing
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from multiprocessing.connection import wait

from qcfmu.cosim import scratch

MAX_POOL_RESTARTS = 2


class PoolFailed(RuntimeError):
    """Worker processes could not be started or kept alive; the run stops."""


#: What ``ProcessPoolExecutor.submit`` raises when the pool cannot start a worker: the
#: forkserver died (EOFError "unexpected EOF" reading the new worker's pid, a broken pipe,
#: a refused connection) or a worker died meanwhile (BrokenProcessPool).
_START_ERRORS = (cf.process.BrokenProcessPool, EOFError, OSError)


class WorkerDied:
    """Result placeholder of a task whose worker process died (repeatedly)."""

    def __init__(self, message: str):
        self.message = message

    def __repr__(self):
        return f"WorkerDied({self.message!r})"


def check_workers(workers: int | None) -> int:
    """``workers`` as an int >= 1 (None = all cores: os.cpu_count(), 1 if unknown); ValueError
    names the range."""
    if workers is None:
        return os.cpu_count() or 1
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"--workers = {workers!r} is outside its allowed range: an integer >= 1")
    return workers


def mp_context(method: str | None = None):
    """The multiprocessing context for workers: forkserver, else spawn."""
    methods = multiprocessing.get_all_start_methods()
    if method is None:
        method = "forkserver" if "forkserver" in methods else "spawn"
    if method not in methods:
        raise ValueError(
            f"start method {method!r} is not available here (allowed: {', '.join(methods)})"
        )
    return multiprocessing.get_context(method)


#: Environment variables that fix the BLAS thread count when numpy loads.
BLAS_ENV = (
    "OPENBLAS_NUM_THREADS",
    "OMP_NUM_THREADS",
    "MKL_NUM_THREADS",
    "BLIS_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
)
_OPENBLAS_GET = (
    "scipy_openblas_get_num_threads64_",
    "scipy_openblas_get_num_threads",
    "openblas_get_num_threads64_",
    "openblas_get_num_threads",
)


def _openblas_libs() -> list:
    """(get, set) thread-count functions of every OpenBLAS loaded in this process (Linux)."""

    try:
        with open("/proc/self/maps") as fh:
            paths = sorted(
                {ln.split()[-1] for ln in fh if "openblas" in ln.lower() and ".so" in ln}
            )
    except OSError:
        return []
    out = []
    for path in paths:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for name in _OPENBLAS_GET:
            get = getattr(lib, name, None)
            put = getattr(lib, name.replace("_get_", "_set_"), None)
            if get is not None and put is not None:
                out.append((get, put))
                break
    return out


@contextlib.contextmanager
def single_threaded_blas():
    """Run the block with every loaded OpenBLAS on one thread, then restore the counts.

    The cases are many small problems: OpenBLAS threads only spin beside them
    (measured: 30 % more wall time and twice the CPU time per case), and on a
    pool they would compete with the other workers.
    """
    libs = _openblas_libs()
    before = [get() for get, _ in libs]
    for _, put in libs:
        put(1)
    try:
        yield
    finally:
        for (_, put), n in zip(libs, before):
            put(n)


def _worker_start(initializer, initargs, slots=None):
    global _RUNNING, _SLOT
    if slots is not None:  # claim this worker's slot of the pool's running-task table
        _RUNNING, claimed, lock = slots
        with lock:
            _SLOT = claimed.value
            claimed.value += 1
    # Ctrl-C goes to the whole process group; only the parent handles it.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    for name in BLAS_ENV:  # before numpy loads (the initializer imports it)
        os.environ[name] = "1"
    _exit_with_parent()
    if initializer is not None:
        initializer(*initargs)
    _worker_blas_single()  # in case numpy was loaded already


def _exit_with_parent() -> None:
    """End this worker when the process that started the pool dies (even by SIGKILL).

    A pool worker waits on its task queue forever once its parent is gone (it
    holds the queue's write end itself), keeping the parent's stdout/stderr
    open.  The parent-process sentinel (spawn and forkserver keep its write
    end open in the parent) becomes readable when the parent dies.
    """

    parent = multiprocessing.parent_process()
    sentinel = getattr(parent, "sentinel", None)
    if sentinel is None:
        return

    def watch():
        wait([sentinel])
        os._exit(3)

    threading.Thread(target=watch, name="qcfmu-parent-watch", daemon=True).start()


class Pool:
    """Workers for the many batches of one run (the backends: the module docstring).

    ``initializer(*initargs)`` runs once per worker (in this process: before the first
    task); a batch whose pool breaks is finished on new pools and the next batch gets a
    new pool.  :meth:`map` yields ``(task, fn(task))`` as tasks finish; close the pool
    with :meth:`close` (or use it as a context manager).
    """

    def __init__(
        self,
        workers: int = 1,
        scheduler: str | None = None,
        initializer: Callable | None = None,
        initargs: tuple = (),
        local: Callable | None = None,
        start_method: str | None = None,
    ):
        self.workers, self.scheduler = workers, scheduler
        self.initializer, self.initargs, self.local = initializer, initargs, local
        self.start_method = start_method
        self.backend = (
            f"dask ({scheduler})" if scheduler else "in-process" if workers == 1 else "process pool"
        )
        self._here = False  # the initializer has run in this process
        self._ex = None  # the process pool of the batches, while it lasts
        self._dask = None  # (client, cluster) while a Dask run lasts
        self._ids = itertools.count(1)  # task ids, unique over the pool's batches

    def __enter__(self):
        return self

    def __exit__(self, exc_type, *exc):
        self.close(now=exc_type is not None)

    def map(self, fn: Callable, tasks: Sequence) -> Iterator:
        """Yield ``(task, fn(task))`` as the tasks finish (see the module docstring)."""
        tasks = list(tasks)
        if not tasks:
            return
        if self.scheduler is not None:
            if self._dask is None:
                self._dask = open_dask(self.scheduler, self.workers)
                if self.initializer is not None:
                    self._dask[0].run(self.initializer, *self.initargs)
            with single_threaded_blas():  # for the tasks run here, in a thread
                yield from _dask_run(self._dask[0], fn, tasks, self.local)
        elif self.workers == 1:
            if not self._here and self.initializer is not None:
                self.initializer(*self.initargs)
            self._here = True
            with single_threaded_blas():
                for t in tasks:
                    yield t, fn(t)
        else:
            yield from self._pool_map(fn, tasks)

    def runs_here(self, task) -> bool:
        """Does :meth:`map` run ``task`` in this process (in-process, or a Dask ``local`` one)?"""
        if self.scheduler is not None:
            return self.local is not None and bool(self.local(task))
        return self.workers == 1

    def close(self, now: bool = False) -> None:
        """Stop the workers: at once (``now``), or once they are idle."""
        if self._ex is not None:
            ex, self._ex = self._ex, None
            _stop(ex) if now else ex.shutdown(wait=True, cancel_futures=True)
        if self._dask is not None:
            (client, cluster), self._dask = self._dask, None
            client.close()
            if cluster is not None:
                cluster.close()

    def _executor(self, workers: int):
        ctx = mp_context(self.start_method)
        if ctx.get_start_method() == "forkserver":
            ctx.set_forkserver_preload(PRELOAD)
        slots = (ctx.RawArray("q", workers), ctx.RawValue("i", 0), ctx.Lock())
        ex = cf.ProcessPoolExecutor(
            max_workers=workers,
            mp_context=ctx,
            initializer=_worker_start,
            initargs=(self.initializer, self.initargs, slots),
        )
        return ex, slots[0]

    def _pool_map(self, fn, tasks):
        """Run on the process pool; tasks on a pool that breaks are suspects, rerun alone.

        When a worker dies the pool breaks; the tasks that were running in it
        become suspects, the others are resubmitted as they were.  Each
        suspect is then rerun on a pool of its own, so a death there is that
        task's: after ``MAX_POOL_RESTARTS + 1`` deaths it is given up
        (``WorkerDied``); a task whose worker was killed from outside completes.
        """
        todo = list(range(len(tasks)))
        suspects: list[int] = []
        deaths: dict[int, int] = {}
        finished = anonymous = start_failures = 0
        while todo or suspects:
            batch = todo if todo else suspects[:1]
            done, broken, running, start_error = yield from self._batch(
                fn, tasks, batch, alone=not todo
            )
            finished += len(done)
            if start_error is not None and not done:
                start_failures += 1
                if start_failures > MAX_POOL_RESTARTS:
                    raise PoolFailed(
                        f"worker processes could not be started {start_failures} times in a row "
                        f"({start_error}); {finished} of {len(tasks)} tasks finished before that"
                    )
                _say(f"worker processes could not be started ({start_error}); starting a new pool")
                continue
            start_failures = 0
            if broken and finished:
                # Recovered from, but never silently: say which cases are rerun.
                lost = [i for i in running if i not in done]
                _say(
                    f"a worker process died; rerunning {len(lost)} case(s) it was running, "
                    f"each on a fresh worker"
                )
            if batch is todo:
                todo = [i for i in todo if i not in done and i not in running]
                suspects += [i for i in running if i not in done]
                # Workers dying before they run anything (killed at start-up) name no suspect.
                anonymous = anonymous + 1 if broken and not running else 0
                if anonymous > MAX_POOL_RESTARTS:
                    if not finished:
                        raise PoolFailed(
                            "the worker processes died before finishing any task, "
                            f"{anonymous} times in a row (a crash at start-up: see the messages "
                            "above; a script that runs studies in parallel needs "
                            "`if __name__ == '__main__':`)"
                        )
                    for i in todo + suspects:
                        yield (
                            tasks[i],
                            WorkerDied(
                                f"a worker process died before this task could run, "
                                f"{anonymous} times in a row (killed, or crashed at start-up)"
                            ),
                        )
                    return
            elif batch[0] in done:
                suspects.pop(0)
            else:
                i = suspects[0]
                deaths[i] = deaths.get(i, 0) + 1
                if deaths[i] > MAX_POOL_RESTARTS:
                    suspects.pop(0)
                    yield (
                        tasks[i],
                        WorkerDied(
                            f"a worker process died while running this task, {deaths[i]} "
                            f"times (killed, or crashed in native code)"
                        ),
                    )

    def _batch(self, fn, tasks, batch, alone: bool):
        """Run ``batch`` (indices) on the pool, or ``alone`` on a pool of its own; yields results.

        Returns ``(done, broken, suspects, start_error)``.  Each worker marks in
        the pool's shared table the id of the task it runs, so the tasks under
        way when the pool broke are known exactly.  ``start_error`` is the
        text of the exception ``submit`` raised (the pool could not start a
        worker), else None.  A pool that broke is stopped; the batches' pool
        is kept for the next batch otherwise.
        """
        if alone:
            ex, running = self._executor(1)
        else:
            if self._ex is None:
                self._ex, self._running = self._executor(self.workers)
            ex, running = self._ex, self._running
        futures: dict = {}
        ids: dict[int, int] = {}
        done: set[int] = set()
        broken = False
        start_error = None
        try:
            try:
                for i in batch:
                    tid = next(self._ids)
                    ids[tid] = i
                    futures[ex.submit(_marked, fn, tid, tasks[i])] = i
            except _START_ERRORS as exc:
                broken = True
                start_error = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
                _stop(ex)
            if not broken:
                for fut in cf.as_completed(futures):
                    i = futures[fut]
                    try:
                        result = fut.result()
                    except cf.process.BrokenProcessPool:
                        broken = True
                        break
                    done.add(i)
                    yield tasks[i], result
            # The pool broke: keep what finished before it did; note what was under way.
            under_way = {ids[v] for v in running if v in ids}
            suspects = []
            for fut, i in futures.items():
                if i in done or not fut.done() or fut.cancelled():
                    continue
                if fut.exception() is None:
                    done.add(i)
                    yield tasks[i], fut.result()
                elif i in under_way:
                    suspects.append(i)
            if start_error is not None:
                suspects += [
                    i for i in batch if i in under_way and i not in done and i not in suspects
                ]
        except BaseException:
            _stop(ex)
            if ex is self._ex:
                self._ex = None
            raise
        if broken and ex is self._ex:
            self._ex = None
        if alone or broken:
            ex.shutdown(wait=True, cancel_futures=True)
        return done, broken, suspects, start_error


def execute(fn: Callable, tasks: Sequence, workers: int = 1, **pool) -> Iterator:
    """Yield ``(task, fn(task))`` as tasks finish, on a :class:`Pool` of their own
    (``pool``: its other options)."""
    tasks = list(tasks)
    if len(tasks) <= 1 and pool.get("scheduler") is None:
        workers = 1  # no pool for one task
    with Pool(workers, **pool) as p:
        yield from p.map(fn, tasks)


def _say(message: str) -> None:
    print(f"qcfmu: {message}", file=sys.stderr, flush=True)


#: Imported by the forkserver before it forks workers.  Kept light on purpose:
#: the heavy imports (scipy, fmpy, matplotlib) then happen in the workers'
#: initializer, in parallel, which starts a pool sooner than spawning workers or
#: preloading everything serially (CHANGELOG.md has the figures).
PRELOAD = ["qcfmu.studies.runner"]


_RUNNING = None  # in a worker: the running-task table of its pool
_SLOT = 0  # in a worker: its entry in that table


def _marked(fn, tid, task):
    """Run ``fn(task)`` in a worker with task ``tid`` marked as under way."""
    _RUNNING[_SLOT] = tid
    result = fn(task)
    _RUNNING[_SLOT] = 0
    return result


def _stop(ex: cf.ProcessPoolExecutor) -> None:
    """Stop a pool now: cancel what is queued and terminate the workers."""
    procs = list(getattr(ex, "_processes", {}).values())
    ex.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        if p.is_alive():
            p.terminate()
    for p in procs:
        p.join(timeout=5)


def _worker_blas_single() -> None:
    """Every loaded OpenBLAS on one thread (a worker's: never restored)."""
    for _, put in _openblas_libs():
        put(1)


def open_dask(scheduler: str, workers: int):
    """(client, cluster or None): connect to the Dask scheduler ``scheduler``, or 'local'.

    'local' starts a LocalCluster of ``workers`` single-threaded processes.
    ValueError (naming the option) when dask.distributed is missing or the
    scheduler cannot be reached.  Close the client, then the cluster.
    """
    try:
        from distributed import Client, LocalCluster  # optional: dask (the cluster extra)
    except ImportError:  # pragma: no cover - depends on the installation
        raise ValueError(
            "--scheduler needs dask.distributed: pip install 'qcfmu[cluster]'"
        ) from None
    cluster = None
    if scheduler == "local":
        with scratch.redirect() as tmp:  # the workers' scratch space: removed at exit
            cluster = LocalCluster(
                n_workers=workers,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                local_directory=tmp,
            )
        client = Client(cluster)
    else:
        try:
            client = Client(scheduler, timeout=10)
        except OSError as exc:
            raise ValueError(
                f"--scheduler {scheduler}: cannot connect to a Dask scheduler "
                f"there ({exc}); give host:port of a running one, or 'local'"
            ) from None
    client.run(_worker_blas_single)
    return client, cluster


def _dask_run(client, fn, tasks, local):
    """Run ``tasks`` on the Dask ``client``, those ``local(task)`` is true of in a thread here."""
    from distributed import as_completed  # optional: dask

    here = [t for t in tasks if local is not None and local(t)]
    remote = [t for t in tasks if not (local is not None and local(t))]
    thread_results: list = []
    thread = None
    if here:

        def run_here():
            for t in here:
                try:
                    thread_results.append((t, fn(t)))
                except BaseException as exc:  # surfaced in the main thread below
                    thread_results.append((t, exc))

        thread = threading.Thread(target=run_here, name="qcfmu-local-tasks", daemon=True)
        thread.start()
    futures = client.map(fn, remote, pure=False)
    index = {f.key: i for i, f in enumerate(futures)}
    for fut in as_completed(futures):
        yield remote[index[fut.key]], fut.result()
    if thread is not None:
        thread.join()
        for t, r in thread_results:
            if isinstance(r, BaseException):
                raise r
            yield t, r
