"""core/ (the code bundled into the FMUs) imports only the standard library and numpy."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

CORE = Path(__file__).resolve().parents[2] / "src" / "qcfmu" / "core"
MODULES = sorted(p.stem for p in CORE.glob("*.py") if p.stem != "__init__")
ALLOWED = frozenset(sys.stdlib_module_names) | {"numpy"}


def _imports(path: Path):
    """(line, module imported, relative level) of every import statement, at any depth."""
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name, 0
        elif isinstance(node, ast.ImportFrom):
            yield node.lineno, node.module or "", node.level


@pytest.mark.parametrize("name", ["__init__", *MODULES])
def test_every_import_statement_is_stdlib_numpy_or_core(name):
    bad = []
    for line, module, level in _imports(CORE / f"{name}.py"):
        if level == 1:  # from .x import y: a sibling in core/
            continue
        if level > 1 or module.split(".")[0] not in ALLOWED:
            bad.append(f"line {line}: {'.' * level}{module}")
    assert not bad, f"core/{name}.py imports outside the standard library and numpy: {bad}"


_GUARD = r'''
import importlib, sys
import numpy  # allowed with everything it imports itself
ALLOWED = frozenset(sys.stdlib_module_names) | {"numpy"}

class Refuse:
    """A meta-path finder that fails every import outside core, numpy and the stdlib."""
    def find_spec(self, name, path=None, target=None):
        top = name.split(".")[0]
        if top in ALLOWED or name == "qcfmu" or name == "qcfmu.core" or name.startswith("qcfmu.core."):
            return None
        raise ImportError(f"core imported {name}")

guard = Refuse()
sys.meta_path.insert(0, guard)
for module in sys.argv[1:]:
    importlib.import_module("qcfmu.core." + module)
sys.meta_path.remove(guard)   # qcfmu's exit handler may import the FMU layer
extra = sorted(m for m in sys.modules if m.startswith("qcfmu") and m != "qcfmu"
               and not m.startswith("qcfmu.core"))
print("ok" if not extra else extra)
'''


@pytest.mark.subprocess
def test_importing_every_core_module_loads_nothing_else():
    r = subprocess.run(
        [sys.executable, "-c", _GUARD, *MODULES], capture_output=True, text=True, timeout=120
    )
    assert r.returncode == 0 and r.stdout.strip() == "ok" and not r.stderr, r.stdout + r.stderr
