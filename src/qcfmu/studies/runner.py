"""The one runner of qcfmu's studies, the optimiser and SEAT: cases in, stored rows out.

A *case* is anything with ``key`` (its values of the study's ``key_columns``),
``study`` (the name of its study), ``describe()`` (words for messages),
``cost`` (relative run time: long cases start first) and ``evaluate()`` (its
row, a dict of the study's columns; an error it raises is that case's
failure).  A *study* (a spec) has ``name``, ``folder`` (relative to the run's
output folder), ``key_columns``, ``columns()``, ``settings()`` and
``cases()``.  Each study kind keeps its own case type; the runner knows only
this protocol.

An :class:`Engine` is one run into one output folder: it holds the folder's
lock (:func:`qcfmu.results.locked_folder`: a second run into the same folder
is refused), one :class:`~qcfmu.studies.executor.Pool` of workers for every
batch (each worker loads the FMUs once, :func:`init_worker`; an FMU is reset
between cases), one row store per study (:class:`~qcfmu.studies.store.RowStore`:
rows appended as cases finish, reused on a rerun) and one progress bar
(:func:`qcfmu.results.progress_bar`, drawn on a terminal only).
:meth:`Engine.run` computes the missing cases of any number of studies at
once, longest first, with *side tasks* on the same pool: a task with
``study = None`` whose result is returned as it is (``lost(message)`` the
result of one whose worker died), or a group of them (the validation: its
``parts()`` run as side tasks, its ``gather(results)`` in this process makes the
group's result as soon as they are in); a result with ``passed``, the run's check, is
:attr:`RunSummary.validation`.  Its ``then`` hooks (a study's figures) run in this
process as soon as their studies are in, while the workers go on with the rest.
Failed cases go to ``<study>.failures.json`` and the others go on; on Ctrl-C
the workers stop, what finished is kept and a rerun resumes.
"""

from __future__ import annotations

import contextlib
import hashlib
import sys
import time
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from qcfmu.cosim import scratch
from qcfmu.cosim.system import (
    CAR_FMU,
    QUARTER_CAR_CONTROLLED,
    QUARTER_CAR_ON_ROAD,
    ROAD_FMU,
    existing_fmu,
)
from qcfmu.results import locked_folder, markdown_table, progress_bar
from qcfmu.studies.executor import Pool, PoolFailed, WorkerDied, check_workers
from qcfmu.studies.store import RowStore, key_of

#: Failed cases printed as they happen (all go to <study>.failures.json).
MAX_PRINTED_FAILURES = 5


def file_digest(path: str | Path) -> str:
    """First 16 hex digits of the SHA-256 of a file; FileNotFoundError names it."""
    return hashlib.sha256(existing_fmu(path).read_bytes()).hexdigest()[:16]


def fmus_of(spec) -> dict[str, str]:
    """The car and road FMU files of a study or a case (its ``car_fmu`` and ``road_fmu``)."""
    return {"car": spec.car_fmu, "road": spec.road_fmu}


def study_id(spec) -> str:
    """Where a study's rows go, relative to the run's folder: ``folder/name`` (or ``name``)."""
    return f"{spec.folder}/{spec.name}" if spec.folder else spec.name


# -------------------------------------------------------------- in a worker


def failure_record(case, exc) -> dict:
    """The parameters of a failed case, its description and the error (with the FMU's log)."""
    rec = dict(zip(case.key_columns, case.key))
    rec.update(
        study=case.study,
        case=case.describe(),
        error=str(exc),
        type=type(exc).__name__,
        messages=list(getattr(exc, "messages", []) or []),
    )
    return rec


def work(task):
    """The worker function: a side task's result, or a case's row or failure as plain data.

    ``{'ok': True, 'row': ...}`` or ``{'ok': False, 'failure': {parameters, error,
    messages}}``, a side task's ``{'side': its result}``; each with ``cpu_s``, the CPU
    time [s] of the thread that ran the task.  Errors come back as data (an FmuError
    does not pickle).
    """
    start = time.thread_time()
    if task.study is None:
        out = {"side": task.evaluate()}
    else:
        try:
            out = {"ok": True, "row": task.evaluate()}
        except Exception as exc:  # an FmuError above all; reported, the others go on
            out = {"ok": False, "failure": failure_record(task, exc)}
    out["cpu_s"] = time.thread_time() - start
    return out


def init_worker(fmus: Mapping[str, str], scratch_dir: str) -> None:
    """Load the FMUs once per worker process (later runs fmi2Reset them): road and car,
    and the controlled system when ``fmus`` names a controller.

    ``scratch_dir``: the parent's temporary folder (``qcfmu.cosim.scratch``): the
    FMUs are unpacked there, so the parent removes them even if the worker is killed.
    Also imports what a case needs (scipy.signal for the comfort filter takes
    about a second), so the first case does not pay for it.
    """
    from qcfmu import reference  # noqa: F401  (heavy: scipy; loaded once, here)
    from qcfmu.comfort import digital_filter  # heavy: scipy
    from qcfmu.cosim import master as cosim  # heavy: fmpy

    scratch.adopt(scratch_dir)
    digital_filter("Wk", 1000.0)
    cosim.master(QUARTER_CAR_ON_ROAD, {"car": fmus["car"], "road": fmus["road"]})
    if "controller" in fmus:
        cosim.master(QUARTER_CAR_CONTROLLED, fmus)


# ---------------------------------------------------------------- a run


@dataclass
class RunSummary:
    """What a run did: per study (:func:`study_id`), rows reused / computed / failed."""

    stores: dict
    reused: dict
    computed: dict
    failed: dict
    wall_s: float
    workers: int
    backend: str
    grids: dict = field(default_factory=dict)  # study -> the case keys of this run's grid
    side: dict = field(default_factory=dict)  # side task -> its result
    #: study (or side task's describe()) -> [s] from this batch's start to its last task's end
    finished_s: dict = field(default_factory=dict)
    #: study (or side task's describe()) -> CPU time [s] of its tasks in this batch
    cpu_s: dict = field(default_factory=dict)
    #: the results of :meth:`Engine.run`'s ``then`` hooks (None: not run yet)
    then: list = field(default_factory=list)

    def rows(self, spec) -> list[dict]:
        """The rows of a study (a spec or its :func:`study_id`) on this run's grid, sorted by
        key (rows of other grids stay in the store but are not reported)."""
        name = spec if isinstance(spec, str) else study_id(spec)
        store = self.stores[name]
        keys = self.grids.get(name)
        if keys is None:
            return store.sorted_rows()
        return [store.rows[k] for k in sorted(set(keys)) if k in store.rows]

    @property
    def validation(self):
        """The report of the run's check (a side result with ``passed``: the validation)."""
        return next((r for r in self.side.values() if hasattr(r, "passed")), None)

    @property
    def ok(self) -> bool:
        passed = self.validation is None or self.validation.passed
        return passed and not any(self.failed.values())

    def line(self, name) -> str:
        """'speed: 4 rows in .../speed.csv (0 reused, 4 computed, 0 failed)'."""
        name = name if isinstance(name, str) else study_id(name)
        store, rows = self.stores[name], self.rows(name)
        other = len(store.rows) - len(rows)
        kept = f"; {other} more row(s) of other grids kept in the file, not reported"
        text = (
            f"{name}: {len(rows)} rows in {store.path} ({self.reused[name]} reused, "
            f"{self.computed[name]} computed, {self.failed[name]} failed{kept if other else ''})"
        )
        if store.failures:
            text += f"\n  failed cases listed in {store.failures_path}"
        return text


class Sections:
    """The wall and CPU time [s] of each section of an engine's run (``Engine.sections``).

    :meth:`time` times a section run in turn (``with engine.sections.time("figures"):``):
    its wall time, and as CPU time this process's plus that of the tasks it ran in other
    processes.  :meth:`shared` adds the sections whose tasks one :meth:`Engine.run`
    batch ran side by side on the pool: each one's wall time runs from the batch's start
    to the end of its last task, its CPU time is its tasks'.  A section timed again adds
    to its times.  :meth:`total` is the whole run so far; :meth:`table` and
    :meth:`lines` say it in markdown and in words.
    """

    def __init__(self, engine: Engine):
        self.engine = engine
        self.times: dict[str, list[float]] = {}  # section -> [wall, CPU] [s]
        self.left_out: list[str] = []

    @contextlib.contextmanager
    def time(self, name: str):
        wall, cpu, elsewhere = time.perf_counter(), time.process_time(), self.engine.cpu_elsewhere
        try:
            yield
        finally:
            cpu_s = time.process_time() - cpu + self.engine.cpu_elsewhere - elsewhere
            self.add(name, time.perf_counter() - wall, cpu_s)

    def add(self, name: str, wall_s: float, cpu_s: float) -> None:
        times = self.times.setdefault(name, [0.0, 0.0])
        times[0] += wall_s
        times[1] += cpu_s

    def shared(self, summary: RunSummary, parts: Mapping[str, Sequence[str]]) -> None:
        """The sections of one batch: {section: the studies (:func:`study_id`) and side tasks
        (their ``describe()``) it is made of}; a section none of whose parts ran is left out."""
        for section, names in parts.items():
            ran = [n for n in names if n in summary.finished_s]
            if not ran:
                self.leave_out(section)
                continue
            self.add(
                section,
                max(summary.finished_s[n] for n in ran),
                sum(summary.cpu_s.get(n, 0.0) for n in ran),
            )

    def leave_out(self, name: str) -> None:
        """Say that the run has no section ``name`` (the table says "left out")."""
        if name not in self.left_out:
            self.left_out.append(name)

    def total(self) -> tuple[float, float]:
        """(wall, CPU) [s] since the engine started: this process's CPU time and that of the
        tasks run in other processes."""
        e = self.engine
        return time.perf_counter() - e.t_start, time.process_time() - e.cpu_start + e.cpu_elsewhere

    def _names(self, order: Sequence[str]) -> list[str]:
        """The sections timed or left out, ``order`` first."""
        return [*order, *(n for n in [*self.times, *self.left_out] if n not in order)]

    def table(self, order: Sequence[str] = ()) -> list[str]:
        """A markdown table: one row per section (``order`` first), then the total."""
        wall, cpu = self.total()
        rows = [
            [n, f"{self.times[n][0]:.1f}", f"{self.times[n][1]:.1f}"]
            if n in self.times
            else [n, "left out", "left out"]
            for n in self._names(order)
            if n in self.times or n in self.left_out
        ]
        rows.append(["total", f"{wall:.1f}", f"{cpu:.1f}"])
        return markdown_table(["section", "wall [s]", "CPU [s]"], rows, align="lrr")

    def lines(self, order: Sequence[str] = ()) -> list[str]:
        """'time: cases 12.3 s wall, 20.1 s CPU' per section timed (``order`` first), and the
        total."""
        wall, cpu = self.total()
        return [
            f"time: {n} {self.times[n][0]:.1f} s wall, {self.times[n][1]:.1f} s CPU"
            for n in self._names(order)
            if n in self.times
        ] + [
            f"time: total {wall:.1f} s wall, {cpu:.1f} s CPU ({self.engine.backend}, "
            f"{self.engine.workers} worker(s))"
        ]


class Engine:
    """One run into ``out_dir``: its lock, pool, stores and progress bar (module docstring).

    ``workers`` (None: all cores), ``scheduler`` (a Dask address or 'local'),
    ``start_method``: as :class:`~qcfmu.studies.executor.Pool`; ``restart``
    discards stored rows; ``fmus``: {"car": path, "road": path, and "controller":
    path for the controlled system} the workers load (default: the car and the
    road qcfmu builds).  Use it as a context manager; the
    stores are rewritten sorted when it closes.
    """

    def __init__(
        self,
        out_dir: str | Path,
        workers: int | None = None,
        scheduler: str | None = None,
        restart: bool = False,
        progress: bool = True,
        start_method: str | None = None,
        fmus: Mapping[str, str | Path] | None = None,
        desc: str = "cases",
    ):
        self.workers = check_workers(workers)
        self.restart = restart
        self.t_start, self.cpu_start = time.perf_counter(), time.process_time()
        fmus = {
            "car": str(CAR_FMU),
            "road": str(ROAD_FMU),
            **{k: str(v) for k, v in (fmus or {}).items()},
        }
        self._lock = locked_folder(out_dir)
        self.out = self._lock.__enter__()
        self.pool = Pool(
            self.workers,
            scheduler,
            init_worker,
            (fmus, str(scratch.root())),
            local=lambda t: t.study is None,
            start_method=start_method,
        )
        self.stores: dict[str, RowStore] = {}
        self.reused: dict[str, int] = {}
        self.computed: dict[str, int] = {}
        self.failed: dict[str, int] = {}
        self.bar = progress_bar(0, desc, "case", progress, smoothing=0.1, leave=True)
        #: CPU time [s] of the tasks run in other processes (the pool's workers) so far
        self.cpu_elsewhere = 0.0
        self.sections = Sections(self)
        self._closed = False

    @property
    def backend(self) -> str:
        return self.pool.backend

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is not None and issubclass(exc_type, (KeyboardInterrupt, PoolFailed)):
            self.bar.close()
            saved = ", ".join(f"{len(s.rows)} rows in {s.path}" for s in self.stores.values())
            what = "interrupted" if issubclass(exc_type, KeyboardInterrupt) else "stopped"
            print(
                f"{what}: {saved or 'no rows'} are kept; rerun the same command to resume",
                file=sys.stderr,
            )
        self.close(now=exc_type is not None)

    def close(self, now: bool = False) -> None:
        """Stop the workers, rewrite the stores sorted, release the folder."""
        if self._closed:
            return
        self._closed = True
        try:
            self.bar.close()
            self.pool.close(now)
            for s in self.stores.values():
                s.finalize()
        finally:
            self._lock.__exit__(None, None, None)

    def expect(self, n: int) -> None:
        """Announce ``n`` more cases to the progress bar (a run of many batches)."""
        self.bar.total = (self.bar.total or 0) + n
        self.bar.refresh()

    def store(self, spec) -> RowStore:
        """The row store of a study, opened once per run (``<out>/<folder>/<name>.csv``)."""
        name = study_id(spec)
        if name not in self.stores:
            folder = self.out / spec.folder
            if folder.exists() and not folder.is_dir():
                raise ValueError(
                    f"{str(folder)!r} (the {spec.name} study's folder) exists and is not a directory"
                )
            folder.mkdir(exist_ok=True)
            self.stores[name] = RowStore(
                folder, spec.name, spec.columns(), spec.settings(), self.restart, spec.key_columns
            )
            self.reused[name] = self.computed[name] = self.failed[name] = 0
        return self.stores[name]

    def run(self, specs: Sequence, side: Sequence = (), then: Sequence = ()) -> RunSummary:
        """Compute every missing case of ``specs`` (and the ``side`` tasks) on the pool.

        Rows already stored (same settings) are reused, and kept even when they
        lie outside the current grid, so a finer grid adds to a coarser one;
        :meth:`RunSummary.rows` gives the rows of the grid asked for only.
        ``then``: ``(names, fn)`` pairs; ``fn(summary)`` runs in this process as soon as
        every task of the studies and side tasks it names (study ids, side tasks'
        ``describe()``) is in, while the workers go on with the rest, and its result is
        ``summary.then[i]``.  A group of side tasks is gathered as soon as its parts are in.
        The tasks of the hooks and of the groups start first (longest first), the others
        follow (longest first), so that this process's share overlaps the pool's.
        """
        todo, owner, grids = [], {}, {}
        for spec in specs:
            store = self.store(spec)
            name = study_id(spec)
            cases = spec.cases()
            grids[name] = [key_of(c.key, spec.key_columns) for c in cases]
            missing = [c for c in cases if c.key not in store]
            self.reused[name] += len(cases) - len(missing)
            owner.update({id(c): name for c in missing})
            todo += missing
        parts = {id(g): g.parts() for g in side if hasattr(g, "parts")}
        group_of = {id(p): g for g in side for p in parts.get(id(g), [])}
        side_tasks = [p for g in side for p in parts.get(id(g), [g])]
        for t in side_tasks:
            owner[id(t)] = t.describe()
        early = {n for names, _ in then for n in names} | {owner[i] for i in group_of}
        tasks = sorted(
            [*side_tasks, *todo], key=lambda c: (owner[id(c)] not in early, -c.cost)
        )  # the hooks' tasks first, each part longest first
        if self.workers == 1 and self.pool.scheduler is None:  # in this process: rows first
            tasks = [t for t in tasks if t.study is not None] + side_tasks
        if self.bar.n + len(todo) > (self.bar.total or 0):
            self.bar.total = self.bar.n + len(todo)
            self.bar.refresh()
        left = Counter(owner[id(t)] for t in tasks)  # tasks not in yet, by study or side task
        side_names = sorted({owner[id(t)] for t in side_tasks})

        def side_state() -> str:
            running = [n for n in side_names if left[n]]
            return ", ".join(running) + " running" if running else "done"

        if side_names:
            self.bar.set_postfix_str(side_state())
        results: dict = {}  # id(side task) -> its result
        side_results: dict = {}
        hooks = [(set(names), fn) for names, fn in then]
        done_hooks: dict[int, object] = {}
        start = time.perf_counter()
        finished: dict[str, float] = {}
        cpu: dict[str, float] = {n: 0.0 for n in grids}

        def summary() -> RunSummary:
            counts = (self.stores, self.reused, self.computed, self.failed)
            return RunSummary(
                *({n: per_study[n] for n in grids} for per_study in counts),
                time.perf_counter() - self.t_start,
                self.workers,
                self.backend,
                grids,
                dict(side_results),
                dict(finished),
                dict(cpu),
                [done_hooks.get(i) for i in range(len(hooks))],
            )

        def run_hooks() -> None:
            for i, (names, fn) in enumerate(hooks):
                if i not in done_hooks and not any(left[n] for n in names):
                    done_hooks[i] = fn(summary())

        run_hooks()  # hooks of studies with nothing to compute
        for task, result in self.pool.map(work, tasks):
            name = owner[id(task)]
            finished[name] = time.perf_counter() - start
            if not isinstance(result, WorkerDied):
                cpu[name] = cpu.get(name, 0.0) + result["cpu_s"]
                if not self.pool.runs_here(task):
                    self.cpu_elsewhere += result["cpu_s"]
            left[name] -= 1
            if task.study is None:
                if isinstance(result, WorkerDied):
                    result = task.lost(result.message) if hasattr(task, "lost") else result
                else:
                    result = result["side"]
                results[id(task)] = result
                g = group_of.get(id(task), task)
                if g is task:
                    side_results[g] = result
                elif all(id(p) in results for p in parts[id(g)]):
                    side_results[g] = g.gather([results[id(p)] for p in parts[id(g)]])
                self.bar.set_postfix_str(side_state())
            else:
                self._record(task, name, result)
                self.bar.update(1)
            run_hooks()
        return summary()

    def _record(self, case, name: str, result) -> None:
        store = self.stores[name]
        if isinstance(result, WorkerDied):
            result = {"ok": False, "failure": failure_record(case, RuntimeError(result.message))}
        if result["ok"]:
            store.append(result["row"])
            self.computed[name] += 1
            return
        store.add_failure(result["failure"])
        self.failed[name] += 1
        n_failed = sum(self.failed.values())
        if n_failed <= MAX_PRINTED_FAILURES:
            self.bar.write(
                f"case failed: {case.study} {case.describe()}: {result['failure']['error']}",
                file=sys.stderr,
            )
        elif n_failed == MAX_PRINTED_FAILURES + 1:
            self.bar.write(
                f"more cases failed; all are listed in {store.failures_path}", file=sys.stderr
            )


def run(specs: Sequence, out_dir: str | Path, side: Sequence = (), **engine) -> RunSummary:
    """:meth:`Engine.run` of ``specs`` on an engine of its own (``engine``: its options)."""
    fmus = engine.pop("fmus", None)
    if fmus is None and specs:
        fmus = fmus_of(specs[0])
    with Engine(out_dir, fmus=fmus, desc="+".join(s.name for s in specs) or "cases", **engine) as e:
        return e.run(specs, side)
