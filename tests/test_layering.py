"""Imports point down the layers of docs/architecture.md, and nowhere else.

Every module under ``src/proact`` is parsed with `ast` (module-level imports and those inside
functions, ``TYPE_CHECKING`` blocks included: a lazy import is still a dependency), and an import
of a higher layer fails the test with the importing file, its line and the imported module. The
few upward imports that exist on purpose are listed in `ALLOWED`, each with its reason.
"""

from __future__ import annotations

import ast
import re
from dataclasses import dataclass
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parent.parent / "src" / "proact"
ARCHITECTURE = Path(__file__).resolve().parent.parent / "docs" / "architecture.md"

#: The layers, inside out: a package may import its own layer and those before it.
LAYERS = (
    "geometry",
    "workspace",
    "robot",
    "data",
    "learning",
    "planning",
    "control",
    "sim",
    "ros2",
    "study",
    "bench",
)
#: Top-level modules every layer may use (they import no layer): file writing, config reading, the
#: error classes, the one event type, the control and source rates, and the package root itself
#: (``from proact import __version__``).
BASE = ("io_atomic", "config_files", "models", "errors", "events", "rates")
#: Top-level entry points above every layer (the ``proact`` command, the demo; the package root
#: ``__init__`` installs the CLI's warning format in worker processes).
TOP = ("__init__", "cli", "demo")

RANK = (
    {name: i for i, name in enumerate(LAYERS)}
    | dict.fromkeys(BASE, -1)
    | {name: len(LAYERS) for name in TOP}
)

#: (importing file relative to src/proact, imported module or package prefix) → why it is allowed.
ALLOWED: dict[tuple[str, str], str] = {
    (
        "workspace/team_check.py",
        "proact.sim",
    ): "the team's geometry is the simulator's (persons, object, "
    "placement); imported inside its functions, docs/architecture.md",
    (
        "workspace/cli.py",
        "proact.sim.cohort",
    ): "`proact workspace check --cohort` loads the persons to fit",
    (
        "data/cli.py",
        "proact.sim.generate",
    ): "`proact data generate` is registered with the data commands but "
    "lives with the simulator that produces the demonstrations",
    (
        "bench/control.py",
        "proact.demo",
    ): "`proact bench control` times the stack demo's start configuration",
}
#: Entries that are expected to disappear while another change lands: not reported as stale.
PENDING: set[tuple[str, str]] = set()


@dataclass(frozen=True)
class Violation:
    path: str  # relative to src/proact
    line: int
    module: str  # the imported module
    importer_layer: str
    imported_layer: str

    def __str__(self) -> str:
        return (
            f"src/proact/{self.path}:{self.line}: imports {self.module} "
            f"({self.imported_layer} is above {self.importer_layer})"
        )


def layer_of_path(path: str) -> str:
    """The layer of a module file `path` relative to src/proact (``"control/qp.py"`` →
    ``control``)."""
    parts = Path(path).parts
    name = parts[0] if len(parts) > 1 else Path(parts[0]).stem
    if name not in RANK:
        raise ValueError(
            f"src/proact/{path}: package {name!r} is in no layer; add it to LAYERS "
            "and to docs/architecture.md's table"
        )
    return name


def _package_of(path: str) -> list[str]:
    """The package a module's relative imports resolve against: its directory (for an
    ``__init__.py`` too, whose package is that directory)."""
    parts = list(Path(path).with_suffix("").parts)
    return ["proact", *parts[:-1]]


def imported_modules(source: str, path: str) -> list[tuple[int, str]]:
    """(line, absolute module) of every import of a ``proact`` module in `source` (any depth)."""
    out: list[tuple[int, str]] = []
    for node in ast.walk(ast.parse(source, filename=path)):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: resolve against the importing module's package
                pkg = _package_of(path)
                base = pkg[: len(pkg) - (node.level - 1)]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            if module == "proact":  # `from proact import sim` imports proact.sim
                out += [(node.lineno, f"proact.{a.name}") for a in node.names]
            else:
                out.append((node.lineno, module))
    return [(line, m) for line, m in out if m == "proact" or m.startswith("proact.")]


def upward_imports(
    source: str, path: str, allowed: dict[tuple[str, str], str] | None = None
) -> list[Violation]:
    """The imports in `source` (the module at `path`, relative to src/proact) of a higher layer,
    less those `allowed` (importing file, module prefix)."""
    allowed = ALLOWED if allowed is None else allowed
    layer = layer_of_path(path)
    found = []
    for line, module in imported_modules(source, path):
        parts = module.split(".")
        target = parts[1] if len(parts) > 1 else "proact"
        if target in RANK:
            rank = RANK[target]
        elif (SRC / target).is_dir() or (SRC / f"{target}.py").is_file():
            raise ValueError(
                f"src/proact/{path}:{line}: imports {module}, whose package {target!r} is in no "
                "layer; add it to LAYERS and to docs/architecture.md's table"
            )
        else:
            # the package root or one of its names (``import proact``,
            # ``from proact import __version__``)
            rank = -1
        if rank <= RANK[layer]:
            continue
        if any(p == path and (module == m or module.startswith(m + ".")) for p, m in allowed):
            continue
        found.append(Violation(path, line, module, layer, target))
    return found


def _modules() -> list[Path]:
    return sorted(f for f in SRC.rglob("*.py") if "__pycache__" not in f.parts)


def test_no_module_imports_a_higher_layer() -> None:
    violations = []
    for f in _modules():
        violations += upward_imports(f.read_text(encoding="utf-8"), f.relative_to(SRC).as_posix())
    assert not violations, "upward imports (docs/architecture.md, 'Layers'):\n" + "\n".join(
        map(str, violations)
    )


def test_every_allowed_upward_import_still_exists() -> None:
    """A stale allow-list entry would let a later upward import in through the back door."""
    stale = []
    for (path, prefix), reason in ALLOWED.items():
        assert reason.strip(), f"ALLOWED[{path!r}, {prefix!r}]: give the reason"
        if (path, prefix) in PENDING:
            continue
        file = SRC / path
        hits = (
            [m for _, m in imported_modules(file.read_text(encoding="utf-8"), path)]
            if file.is_file()
            else []
        )
        if not any(m == prefix or m.startswith(prefix + ".") for m in hits):
            stale.append(f"{path} -> {prefix}")
    assert not stale, f"allow-list entries without their import any more (remove them): {stale}"


def test_the_checker_finds_upward_imports_at_any_depth() -> None:
    source = (
        "from __future__ import annotations\n"
        "import numpy as np\n"
        "from proact.geometry.lie import adjoint\n"  # down: fine
        "from proact.control.low_level import LowLevelController\n"  # same layer: fine
        "import proact.sim.objects as objects\n"  # line 5: up
        "def f():\n"
        "    from proact.study.runner import run_trial\n"  # line 7: up, inside a function
        "    from proact import bench\n"  # line 8: up, via the package root
        "    from proact import io_atomic, __version__\n"  # base and root: fine
        "class C:\n"
        "    def g(self):\n"
        "        from ..ros2 import mcap_export\n"  # line 12: up, relative
        "        from .qp import WholeBodyQP\n"  # relative, same layer: fine
    )
    found = upward_imports(source, "control/transport.py", allowed={})
    assert [(v.line, v.module) for v in found] == [
        (5, "proact.sim.objects"),
        (7, "proact.study.runner"),
        (8, "proact.bench"),
        (12, "proact.ros2"),
    ]
    assert "src/proact/control/transport.py:7: imports proact.study.runner" in str(found[1])
    # an allow-list entry covers exactly its file and module prefix
    allowed = {("control/transport.py", "proact.sim"): "test"}
    assert [v.line for v in upward_imports(source, "control/transport.py", allowed=allowed)] == [
        7,
        8,
        12,
    ]
    assert len(upward_imports(source, "control/other.py", allowed=allowed)) == 4
    # the same source is legal higher up
    assert upward_imports(source, "bench/x.py", allowed={}) == []
    assert upward_imports("from proact.cli import main\n", "demo.py", allowed={}) == []
    assert [
        v.module for v in upward_imports("from proact.demo import x\n", "study/x.py", allowed={})
    ] == ["proact.demo"]


def test_a_package_in_no_layer_is_an_error() -> None:
    with pytest.raises(ValueError, match="'newpkg' is in no layer"):
        layer_of_path("newpkg/x.py")


def test_the_architecture_table_lists_the_layers_in_this_order() -> None:
    rows = re.findall(
        r"^\| `proact\.(\w+)` \|", ARCHITECTURE.read_text(encoding="utf-8"), flags=re.M
    )
    assert tuple(rows) == LAYERS, (
        f"docs/architecture.md's layer table: {rows}, the test's LAYERS: {list(LAYERS)}"
    )


def test_the_control_layers_container_size_is_the_simulators() -> None:
    """`make_controller`'s default object size is held in the control layer (it may not import
    the simulator); it must stay the simulator's container."""
    from proact.control.factory import CONTAINER_SIZE_M
    from proact.sim.objects import object_preset

    assert tuple(object_preset("container").size) == pytest.approx(CONTAINER_SIZE_M, abs=0)
