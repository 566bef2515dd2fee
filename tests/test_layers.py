"""The layer order of docs/ARCHITECTURE.md, checked from the imports of src/ (with ast).

Every import counts: at module level, inside functions (lazy imports) and under
``if TYPE_CHECKING``. A module may import its own layer and the layers below it, never one above;
``io``, ``fabric`` and ``dem`` share a layer but do not import each other, except ``io`` may
import ``fabric``. Run it alone: ``python -m pytest tests/test_layers.py -q``.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGE = "voidfabric"

#: layer of every top-level module or subpackage of voidfabric, lowest first
LAYERS: dict[str, int] = {
    "errors": 0, "_json": 0, "_version": 0, "_jit": 0, "parallel": 0, "_safefs": 0,
    "cell": 1,
    "boxes": 2,
    "snapshot": 3,
    "io": 4, "fabric": 4, "dem": 4,
    "store": 5, "cache": 5,
    "config": 6,
    "protocols": 7,
    "analysis": 8,
    "plots": 9,
    "sweep": 10, "study": 10,
    "testing": 11,
    "cli": 12,
    "__init__": 13,  # the package root (the public API) sits on top of it all
}

#: modules of one layer that must not import each other (importer -> importee allowed)
SEPARATE = {"io", "fabric", "dem"}
ALLOWED_SIDEWAYS = {("io", "fabric")}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC).with_suffix("").parts)
    if parts[-1] == "__init__" and len(parts) > 1:
        parts = parts[:-1]
    return ".".join(parts)


def _is_module(name: str) -> bool:
    base = SRC.joinpath(*name.split("."))
    return base.with_suffix(".py").is_file() or (base / "__init__.py").is_file()


def _imported_modules(path: Path) -> list[tuple[int, str]]:
    """(line, absolute module name) of every voidfabric import in ``path``."""
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out: list[tuple[int, str]] = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base_parts = package.split(".")
                base_parts = base_parts[: len(base_parts) - (node.level - 1)]
                base = ".".join(base_parts + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            for alias in node.names:
                sub = f"{base}.{alias.name}"
                out.append((node.lineno, sub if _is_module(sub) else base))
    return [(line, m) for line, m in out if m == PACKAGE or m.startswith(PACKAGE + ".")]


def _unit(module: str) -> str:
    """The top-level module or subpackage a module belongs to ('__init__' for the root)."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def layer_violations() -> list[str]:
    """Every import of src/ that runs upward, or sideways between separate layers."""
    problems = []
    for path in sorted((SRC / PACKAGE).rglob("*.py")):
        importer = _module_name(path)
        unit = _unit(importer)
        if unit not in LAYERS:
            problems.append(f"{path.relative_to(SRC)}: not in the layer table of test_layers.py")
            continue
        for line, imported in _imported_modules(path):
            target = _unit(imported)
            if target not in LAYERS or target == unit:
                continue
            where = f"{path.relative_to(SRC)}:{line}: {importer} imports {imported}"
            if LAYERS[target] > LAYERS[unit]:
                problems.append(f"{where} (layer {target} is above {unit})")
            elif (LAYERS[target] == LAYERS[unit] and {unit, target} <= SEPARATE
                  and (unit, target) not in ALLOWED_SIDEWAYS):
                problems.append(f"{where} ({unit} and {target} do not import each other)")
    return problems


#: known upward imports being removed by open work; an entry that no longer occurs fails the
#: test below, so this list only shrinks
PENDING: set[tuple[str, str]] = set()


def _pair(problem: str) -> tuple[str, str]:
    importer, _, rest = problem.partition(": ")[2].partition(" imports ")
    return importer, rest.split(" ")[0]


def test_every_module_imports_only_its_own_layer_and_below():
    problems = layer_violations()
    new = [p for p in problems if _pair(p) not in PENDING]
    assert not new, "layer order broken:\n" + "\n".join(new)
    gone = PENDING - {_pair(p) for p in problems}
    assert not gone, f"remove {sorted(gone)} from PENDING in tests/test_layers.py: fixed"


@pytest.mark.parametrize(("source", "importer", "expected"), [
    ("from ..store import RunWriter\n", "voidfabric/io/x.py", "layer store is above io"),
    ("def f():\n    from voidfabric.plots import report\n", "voidfabric/analysis/x.py",
     "layer plots is above analysis"),
    ("from ..dem import Simulation\n", "voidfabric/fabric/x.py", "do not import each other"),
    ("from . import cell as geometry\n", "voidfabric/errors.py", "layer cell is above errors"),
])
def test_the_check_catches_upward_and_sideways_imports(tmp_path, monkeypatch, source, importer,
                                                       expected):
    tree = tmp_path / "src"
    for module in ("errors", "cell", "store", "plots/__init__", "plots/report", "dem/__init__",
                   "io/__init__", "analysis/__init__", "fabric/__init__", "__init__"):
        f = tree / PACKAGE / f"{module}.py"
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_text("")
    (tree / importer).write_text(source)
    monkeypatch.setattr(sys.modules[__name__], "SRC", tree)
    problems = layer_violations()
    assert any(expected in p for p in problems), problems


def test_downward_and_allowed_sideways_imports_pass(tmp_path, monkeypatch):
    tree = tmp_path / "src"
    files = {
        "voidfabric/__init__.py": "from .cli import main\n",
        "voidfabric/errors.py": "",
        "voidfabric/cell.py": "from .errors import DataError\n",
        "voidfabric/fabric/__init__.py": "from ..cell import wrap\n",
        "voidfabric/io/__init__.py": "from ..fabric import describe\n",
        "voidfabric/cli/__init__.py": "import voidfabric.io\nfrom .. import fabric\n",
    }
    for rel, text in files.items():
        (tree / rel).parent.mkdir(parents=True, exist_ok=True)
        (tree / rel).write_text(text)
    monkeypatch.setattr(sys.modules[__name__], "SRC", tree)
    assert layer_violations() == []
