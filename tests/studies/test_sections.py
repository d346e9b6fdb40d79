"""The wall and CPU time of each section of a run (runner.Sections), and report.md's table."""

from __future__ import annotations

import re
import time
from dataclasses import dataclass

import pytest

from qcfmu.cli import app as cli
from qcfmu.studies.paper import SECTIONS
from qcfmu.studies.runner import Engine


def _burn(seconds: float) -> None:
    """Spend ``seconds`` of this thread's CPU time."""
    end = time.thread_time() + seconds
    while time.thread_time() < end:
        pass


@dataclass(frozen=True)
class Burn:
    """A case that spends ``cpu`` seconds of CPU time and returns its key."""

    n: int
    cpu: float
    study: str = "burn"
    key_columns = ("n",)

    @property
    def key(self):
        return (self.n,)

    cost = 1.0

    def describe(self) -> str:
        return f"n={self.n}"

    def evaluate(self) -> dict:
        _burn(self.cpu)
        return {"n": self.n, "value": 2.0 * self.n}


@dataclass(frozen=True)
class BurnStudy:
    name: str
    count: int
    cpu: float
    folder: str = ""
    key_columns = ("n",)

    def columns(self):
        return ["n", "value"]

    def settings(self):
        return {"cpu": self.cpu}

    def cases(self):
        return [Burn(n, self.cpu, self.name) for n in range(self.count)]


@dataclass(frozen=True)
class Side:
    """A side task (no study) that spends ``cpu`` seconds."""

    cpu: float
    study = None
    cost = 1e30

    def describe(self) -> str:
        return "check"

    def evaluate(self):
        _burn(self.cpu)
        return "checked"


@dataclass(frozen=True)
class Part:
    """One part of a :class:`Group`: spends ``cpu`` seconds, returns its number and pid."""

    n: int
    cpu: float
    study = None

    @property
    def cost(self) -> float:
        return 1e30 - self.n  # first, in order

    def describe(self) -> str:
        return "group"

    def evaluate(self):
        import os

        _burn(self.cpu)
        return (self.n, os.getpid())


class Group:
    """A side task made of parts run on the pool, its result gathered in the parent."""

    def __init__(self, count: int, cpu: float):
        self.count, self.cpu, self.gathered = count, cpu, None

    def describe(self) -> str:
        return "group"

    def parts(self):
        return [Part(n, self.cpu) for n in range(self.count)]

    def gather(self, outcomes):
        self.gathered = list(outcomes)
        return sum(n for n, _ in outcomes)


@pytest.mark.parametrize("workers", [1, 2])
def test_a_side_group_runs_its_parts_on_the_pool_and_gathers_them_in_order(tmp_path, workers):
    import os

    group = Group(6, 0.05)
    with Engine(tmp_path / "out", workers=workers, progress=False) as e:
        summary = e.run([BurnStudy("a", 4, 0.05)], [group, Side(0.05)])
        e.sections.shared(summary, {"group": ["group"]})
    assert summary.side[group] == 15 and summary.side[Side(0.05)] == "checked"
    assert [n for n, _ in group.gathered] == list(range(6))  # the parts' order
    pids = {pid for _, pid in group.gathered}
    assert (pids == {os.getpid()}) if workers == 1 else (os.getpid() not in pids)
    assert summary.cpu_s["group"] == pytest.approx(0.3, abs=0.08)  # its parts' CPU, summed
    assert e.sections.times["group"][1] == summary.cpu_s["group"]


@dataclass(frozen=True)
class Waits(Burn):
    """A case that waits (30 s at most) for the file ``flag`` before it returns its row."""

    flag: str = ""

    def evaluate(self) -> dict:
        import os

        end = time.monotonic() + 30.0
        while not os.path.exists(self.flag) and time.monotonic() < end:
            time.sleep(0.01)
        return {"n": self.n, "value": float(os.path.exists(self.flag))}


@dataclass(frozen=True)
class WaitingStudy(BurnStudy):
    flag: str = ""

    def cases(self):
        return [Waits(n, 0.0, self.name, self.flag) for n in range(self.count)]


@pytest.mark.parametrize("workers", [1, 2])
def test_a_then_hook_runs_here_once_its_studies_are_in_while_the_pool_goes_on(tmp_path, workers):
    """b's cases wait for the file a's hook writes: they end with value 1 only if the hook ran
    while the batch still ran (a's cases start first: the hook's tasks go first)."""
    flag = tmp_path / "drawn"
    seen = {}

    def hook(summary):
        seen["rows"] = len(summary.rows("a"))
        flag.write_text("")
        return "figures"

    studies = [WaitingStudy("b", 4, 0.0, flag=str(flag)), BurnStudy("a", 3, 0.01)]
    group = Group(2, 0.01)
    with Engine(tmp_path / "out", workers=workers, progress=False) as e:
        hooks = [(["a"], hook), (["group"], lambda summary: summary.side[group])]
        summary = e.run(studies, [group], hooks)
    assert summary.then == ["figures", 1] and seen["rows"] == 3
    assert [r["value"] for r in summary.rows("b")] == [1.0] * 4


@pytest.mark.parametrize("workers", [1, 2])
def test_each_section_gets_its_tasks_cpu_and_the_serial_ones_their_own(tmp_path, workers):
    with Engine(tmp_path / "out", workers=workers, progress=False) as e:
        summary = e.run([BurnStudy("a", 4, 0.05), BurnStudy("b", 2, 0.2)], [Side(0.1)])
        e.sections.shared(summary, {"one": ["a"], "two": ["b", "check"], "none": ["c"]})
        with e.sections.time("serial"):
            _burn(0.1)
        with e.sections.time("serial"):  # a section timed twice adds up
            _burn(0.1)
        rows = "\n".join(e.sections.table(("none", "one", "two", "serial")))
        lines = e.sections.lines()
    assert summary.side == {Side(0.1): "checked"}
    assert summary.cpu_s["a"] == pytest.approx(0.2, abs=0.05)
    assert summary.cpu_s["b"] == pytest.approx(0.4, abs=0.05)
    assert summary.cpu_s["check"] == pytest.approx(0.1, abs=0.05)
    one, two = e.sections.times["one"], e.sections.times["two"]
    assert one[1] == summary.cpu_s["a"] and two[1] == summary.cpu_s["b"] + summary.cpu_s["check"]
    # a shared section's wall time: from the batch's start to the end of its last task
    assert one[0] == summary.finished_s["a"] and two[0] == max(
        summary.finished_s["b"], summary.finished_s["check"]
    )
    assert e.sections.times["serial"][1] == pytest.approx(0.2, abs=0.05)
    assert e.sections.times["serial"][0] >= 0.2 - 0.02  # wall >= CPU on one thread
    assert "none" not in e.sections.times and "none" in e.sections.left_out
    assert rows.splitlines()[2] == "| none | left out | left out |"
    assert [r.split(" | ")[0] for r in rows.splitlines()[2:]] == [
        "| none",
        "| one",
        "| two",
        "| serial",
        "| total",
    ]
    wall, cpu = e.sections.total()
    # the total CPU counts the workers' tasks once, wherever they ran
    assert cpu >= 0.2 + 0.4 + 0.1 + 0.2 - 0.05
    assert lines[-1].startswith("time: total ") and len(lines) == 4


def _cells(text: str, section: str) -> tuple[str, str]:
    m = re.search(rf"^\| {section} \| ([^|]+) \| ([^|]+) \|$", text, re.M)
    assert m, section
    return m.group(1).strip(), m.group(2).strip()


@pytest.mark.slow
def test_report_has_a_time_row_per_section_with_numbers(tmp_path, capsys):
    out = tmp_path / "paper"
    small = (
        "paper --lengths 1 --speeds 10,20 --dampings 600 --stiffnesses 2500 "
        "--damping-other-lengths none --validation quick --roughness none --optimize none "
        "--control none --workers 1 --no-progress --out"
    )
    code = cli.main([*small.split(), str(out)])
    printed = capsys.readouterr().out
    assert code == 0
    text = (out / "report.md").read_text()
    assert "## Time" in text
    for section in ("cases", "validation", "figures", "report", "total"):
        wall, cpu = map(float, _cells(text, section))
        assert wall >= 0.0 and cpu >= 0.0, section
        assert re.search(rf"^time: {section} [0-9.]+ s wall, [0-9.]+ s CPU", printed, re.M)
    for section in ("roughness", "control", "optimisation"):
        assert _cells(text, section) == ("left out", "left out")
    rows = [ln.split(" | ")[0][2:] for ln in text.split("## Time")[1].splitlines() if "| " in ln]
    assert rows[1:] == [*SECTIONS, "total"]  # after the header, in the paper's order
    # the validation and the figures did real work: CPU time > 0 s
    assert float(_cells(text, "validation")[1]) > 0.0 and float(_cells(text, "figures")[1]) > 0.0
