"""The layers of docs/architecture.md, kept: every import in gcs_alliance/ and sitl_mock/
points down the layer map, and no two modules import each other, directly or round a cycle.

Read from the source with ``ast`` (imports inside functions count too), so it needs no import
of the package and fails with the offending file and line.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

#: gcs_alliance's packages, lowest first: each may import only those before it (and itself).
LAYERS = (
    "core",
    "mission",
    "record",
    "fleet",
    "link",
    "missionproto",
    "sim",
    "study",
    "orchestrator",
    "ui",
    "cli",
)
#: Top-level modules every layer may use; they import nothing of ours but each other.
BASE = ("errors", "argv")
#: What sitl_mock may use of gcs_alliance: the pure core and the mission file model.
SIMULATOR_MAY_USE = ("core", "mission", *BASE)


def _modules() -> Iterator[tuple[str, Path]]:
    for top in ("gcs_alliance", "sitl_mock"):
        for path in sorted((ROOT / top).rglob("*.py")):
            rel = path.relative_to(ROOT).with_suffix("")
            parts = list(rel.parts)
            if parts[-1] == "__init__":
                parts.pop()
            yield ".".join(parts), path


def _type_only_lines(tree: ast.AST) -> set[int]:
    """Lines of the imports under ``if TYPE_CHECKING:`` (for annotations only; never run)."""
    lines: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and getattr(node.test, "id", None) == "TYPE_CHECKING":
            for inner in node.body:
                for sub in ast.walk(inner):
                    if isinstance(sub, ast.Import | ast.ImportFrom):
                        lines.add(sub.lineno)
    return lines


def _imports(module: str, path: Path, at_run_time: bool = False) -> Iterator[tuple[str, int]]:
    """(imported module, line) of every import in the file, relative ones resolved;
    ``at_run_time``: without those under ``if TYPE_CHECKING:``."""
    tree = ast.parse(path.read_text(), str(path))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    skip = _type_only_lines(tree) if at_run_time else set()
    for node in ast.walk(tree):
        if getattr(node, "lineno", None) in skip:
            continue
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, node.lineno
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            yield base, node.lineno
            for alias in node.names:  # ``from pkg import module``
                yield f"{base}.{alias.name}", node.lineno


def _layer(module: str) -> str | None:
    """``gcs_alliance.link.network`` -> ``link``; ``sitl_mock.x`` -> ``sitl_mock``."""
    parts = module.split(".")
    if parts[0] == "sitl_mock":
        return "sitl_mock"
    if parts[0] != "gcs_alliance":
        return None
    if len(parts) == 1 or (parts[1].startswith("__") and parts[1] != "__main__"):
        return "__init__"  # the package itself (``from gcs_alliance import __version__``)
    return parts[1]


def _allowed(importer: str, imported: str) -> bool:
    if importer == imported or imported in BASE or imported == "__init__":
        return True
    if importer == "sitl_mock":
        return imported in SIMULATOR_MAY_USE
    if importer in BASE:
        return False
    if importer == "__main__":
        return imported == "cli"
    if imported == "sitl_mock":
        return importer == "cli"  # demo runs a mock swarm beside the ground station
    if importer in LAYERS and imported in LAYERS:
        return LAYERS.index(imported) < LAYERS.index(importer)
    return False


def test_every_package_is_in_the_layer_map() -> None:
    packages = {p.name for p in (ROOT / "gcs_alliance").iterdir() if (p / "__init__.py").exists()}
    modules = {p.stem for p in (ROOT / "gcs_alliance").glob("*.py")}
    assert packages == set(LAYERS), "a package of gcs_alliance/ is missing from LAYERS"
    assert modules == {"__init__", "__main__", *BASE}


def test_imports_point_down_the_layers() -> None:
    wrong = []
    for module, path in _modules():
        src = _layer(module)
        assert src is not None
        for target, line in _imports(module, path):
            dst = _layer(target)
            if dst is not None and not _allowed(src, dst):
                wrong.append(f"{path.relative_to(ROOT)}:{line}: {src} imports {target}")
    assert not wrong, "imports against the layer map:\n" + "\n".join(wrong)


def test_no_import_cycles() -> None:
    known = dict(_modules())
    graph: dict[str, set[str]] = {m: set() for m in known}
    for module, path in known.items():
        # a type-only import back (``if TYPE_CHECKING:``) names a type; it imports nothing
        for target, _ in _imports(module, path, at_run_time=True):
            if target in known and target != module:
                graph[module].add(target)
    # a package's __init__ re-exporting its modules is not a cycle with them
    for module in graph:
        graph[module] = {t for t in graph[module] if not module.startswith(t + ".")}
    cycles: list[list[str]] = []
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for t in sorted(graph[m]):
            if state.get(t) == 1:
                cycles.append([*stack[stack.index(t) :], t])
            elif t not in state:
                visit(t)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)
    assert not cycles, "import cycles:\n" + "\n".join(" -> ".join(c) for c in cycles)


def test_the_checks_catch_a_wrong_import() -> None:
    """The rules themselves: an upward import and a simulator using the ground station fail."""
    assert not _allowed("core", "fleet")
    assert not _allowed("fleet", "link")
    assert not _allowed("link", "orchestrator")
    assert not _allowed("sitl_mock", "link")
    assert not _allowed("orchestrator", "sitl_mock")
    assert _allowed("cli", "sitl_mock") and _allowed("link", "fleet")
