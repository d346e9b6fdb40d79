"""Running many independent tasks: in-process, on a process pool, or on Dask.

:func:`execute` takes a picklable function and a list of tasks and yields
``(task, result)`` as each finishes, whatever the backend:

- ``workers == 1`` and no scheduler: in this process, in order.
- ``workers > 1``: a :class:`concurrent.futures.ProcessPoolExecutor` whose
  workers are started with the ``forkserver`` method (``spawn`` where there is
  none; never ``fork``: a worker must not inherit FMU libraries a parent has
  loaded).  Each worker runs ``initializer`` once, e.g. to load the FMUs.
- ``scheduler``: ``"local"`` starts a :class:`dask.distributed.LocalCluster`
  of ``workers`` single-threaded processes; anything else is the address of
  an existing Dask scheduler.  Tasks for which ``local(task)`` is true are
  run in this process, in a background thread, instead (e.g. one that writes
  files on this machine).

The function should catch its own errors and return them as data: an
exception escaping it stops the run.  If a worker process dies, the pool is
restarted and the unfinished tasks resubmitted, at most ``MAX_POOL_RESTARTS``
times; what is still unfinished after that is yielded as
``(task, WorkerDied(...))``.  A pool that breaks before finishing any task
(workers dying at start-up) raises RuntimeError instead.  On KeyboardInterrupt the workers are stopped
and the interrupt re-raised; what finished has been yielded already.  A
worker whose parent dies (killed with SIGKILL) exits by itself.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
import signal
import threading
from typing import Callable, Iterator, Sequence

MAX_POOL_RESTARTS = 2


class WorkerDied:
    """Result placeholder of a task whose worker process died (repeatedly)."""

    def __init__(self, message: str):
        self.message = message

    def __repr__(self):
        return f"WorkerDied({self.message!r})"


def default_workers() -> int:
    """All cores: os.cpu_count() (1 if unknown)."""
    return os.cpu_count() or 1


def check_workers(workers: int | None) -> int:
    """``workers`` as an int >= 1 (None = all cores); ValueError names the range."""
    if workers is None:
        return default_workers()
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"--workers = {workers!r} is outside its allowed range: an integer >= 1")
    return workers


def mp_context(method: str | None = None):
    """The multiprocessing context for workers: forkserver, else spawn."""
    methods = multiprocessing.get_all_start_methods()
    if method is None:
        method = "forkserver" if "forkserver" in methods else "spawn"
    if method not in methods:
        raise ValueError(f"start method {method!r} is not available here "
                         f"(allowed: {', '.join(methods)})")
    return multiprocessing.get_context(method)


def _worker_start(initializer, initargs):
    # Ctrl-C goes to the whole process group; only the parent handles it.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _exit_with_parent()
    if initializer is not None:
        initializer(*initargs)


def _exit_with_parent() -> None:
    """End this worker when the process that started the pool dies (even by SIGKILL).

    A pool worker waits on its task queue forever once its parent is gone (it
    holds the queue's write end itself), keeping the parent's stdout/stderr
    open.  The parent-process sentinel (spawn and forkserver keep its write
    end open in the parent) becomes readable when the parent dies.
    """
    from multiprocessing.connection import wait

    parent = multiprocessing.parent_process()
    sentinel = getattr(parent, "sentinel", None)
    if sentinel is None:
        return

    def watch():
        wait([sentinel])
        os._exit(3)

    threading.Thread(target=watch, name="qcfmu-parent-watch", daemon=True).start()


def execute(fn: Callable, tasks: Sequence, workers: int = 1, scheduler: str | None = None,
            initializer: Callable | None = None, initargs: tuple = (),
            local: Callable | None = None, start_method: str | None = None) -> Iterator:
    """Yield ``(task, fn(task))`` as tasks finish (see the module docstring)."""
    tasks = list(tasks)
    if scheduler is not None:
        yield from _dask(fn, tasks, workers, scheduler, local, initializer, initargs)
    elif workers == 1 or len(tasks) <= 1:
        if initializer is not None:
            initializer(*initargs)
        for t in tasks:
            yield t, fn(t)
    else:
        yield from _pool(fn, tasks, workers, initializer, initargs, start_method)


#: Imported by the forkserver before it forks workers.  Kept light on purpose:
#: the heavy imports (numpy, scipy, fmpy) then happen in the workers' initializer,
#: in parallel.  Measured on 2 cores, pool start + FMU load to the first
#: result: forkserver with this preload 0.65-1.2 s, spawn 0.75-1.4 s,
#: forkserver preloading numpy/scipy/fmpy/qcfmu 1.2-1.6 s (serial imports).
PRELOAD = ["qcfmu.studies"]


def _pool(fn, tasks, workers, initializer, initargs, start_method):
    ctx = mp_context(start_method)
    if ctx.get_start_method() == "forkserver":
        ctx.set_forkserver_preload(PRELOAD)
    pending = list(range(len(tasks)))
    restarts = finished = 0
    while pending:
        ex = cf.ProcessPoolExecutor(max_workers=min(workers, len(pending)), mp_context=ctx,
                                    initializer=_worker_start, initargs=(initializer, initargs))
        futures = {ex.submit(fn, tasks[i]): i for i in pending}
        done: set[int] = set()
        try:
            for fut in cf.as_completed(futures):
                i = futures[fut]
                try:
                    result = fut.result()
                except cf.process.BrokenProcessPool:
                    break
                done.add(i)
                yield tasks[i], result
            # The pool broke: keep what finished before it did.
            for fut, i in futures.items():
                if i not in done and fut.done() and not fut.cancelled() \
                        and fut.exception() is None:
                    done.add(i)
                    yield tasks[i], fut.result()
        except BaseException:
            _stop(ex)
            raise
        ex.shutdown(wait=True, cancel_futures=True)
        pending = [i for i in pending if i not in done]
        finished += len(done)
        if pending and not finished:
            raise RuntimeError(
                "the worker processes died before finishing any task (see the messages above; "
                "a script that runs studies in parallel needs `if __name__ == '__main__':`)")
        if pending:
            restarts += 1
            if restarts > MAX_POOL_RESTARTS:
                for i in pending:
                    yield tasks[i], WorkerDied(
                        f"a worker process died while this task was pending, "
                        f"{restarts} times (killed, or crashed in native code)")
                return


def _stop(ex: cf.ProcessPoolExecutor) -> None:
    """Stop a pool now: cancel what is queued and terminate the workers."""
    procs = list(getattr(ex, "_processes", {}).values())
    ex.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        if p.is_alive():
            p.terminate()
    for p in procs:
        p.join(timeout=5)


def _dask(fn, tasks, workers, scheduler, local, initializer, initargs):
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:  # pragma: no cover - depends on the installation
        raise ValueError("--scheduler needs dask.distributed: pip install 'qcfmu[cluster]'") \
            from None
    cluster = None
    if scheduler == "local":
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None)
        client = Client(cluster)
    else:
        try:
            client = Client(scheduler, timeout=10)
        except OSError as exc:
            raise ValueError(f"--scheduler {scheduler}: cannot connect to a Dask scheduler "
                             f"there ({exc}); give host:port of a running one, or 'local'") \
                from None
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
    try:
        if initializer is not None:
            client.run(initializer, *initargs)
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
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
