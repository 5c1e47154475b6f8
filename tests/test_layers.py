"""The import contract of DESIGN.md: layers and no cycles, read from the source with ``ast``.

Layers, top to bottom (a module may import its own layer or a lower one)::

    cli -> app -> outputs -> optimal -> sim -> controllers | estimation -> physics -> config

Below them all, the start-up room ``tiltcli/_runtime/`` (compilation, caches, the
ahead-of-time extension): every layer may import it, it imports none. Besides it only the
package ``__init__.py`` files and two modules of constants (``_version``, ``_api_names``)
stand outside the layers (``tiltcli/__main__.py`` is the entry point, above ``cli``).
There is no list of allowed exceptions. Module-level mutable state lives in the runtime
room only (:func:`test_no_module_level_state_outside_the_runtime_room`).
Every import counts, at module level or inside a function (both run); imports under
``if TYPE_CHECKING:`` count for the layers but not for cycles (they never run).
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "tiltcli"

LAYERS = {
    "_runtime": -1,  # start-up machinery: imports no layer (compiles what its table names)
    "config": 0,
    "physics": 1,
    "controllers": 2,
    "estimation": 2,
    "sim": 3,
    "optimal": 4,  # minimum-time conversion (CasADi + IPOPT) on the same model; re-flies in sim
    "outputs": 5,
    "app": 6,  # one typed function per command: config + options -> a result with .write()
    "cli": 7,
    "api": 8,  # tiltcli/api.py: the Python API, beside the CLI and on top of everything
}
ENTRY = {"tiltcli.__main__"}
INFRASTRUCTURE = {"tiltcli", "tiltcli._version", "tiltcli._api_names"}


@dataclass(frozen=True)
class Import:
    importer: str
    imported: str
    line: int
    type_checking: bool


def module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _walk(node: ast.AST, guarded: bool = False) -> Iterator[tuple[ast.AST, bool]]:
    """Every node with whether it sits under ``if TYPE_CHECKING:``."""
    for child in ast.iter_child_nodes(node):
        if isinstance(child, ast.If) and _is_type_checking(child.test):
            for sub in child.body:
                yield sub, True
                yield from _walk(sub, True)
            for sub in child.orelse:
                yield sub, guarded
                yield from _walk(sub, guarded)
            continue
        yield child, guarded
        yield from _walk(child, guarded)


def imports_of(path: Path, root: Path, modules: set[str]) -> list[Import]:
    """The tiltcli modules ``path`` imports (``from pkg import sub`` names the submodule)."""
    name = module_name(path, root)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    out = []
    for node, guarded in _walk(tree):
        targets: list[str] = []
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                base = ".".join([*anchor, base] if base else anchor)
            targets = [
                f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base for a in node.names
            ]
        for target in targets:
            while target and target not in modules:  # import a.b.c of a module a.b
                target = target.rpartition(".")[0]
            if target.startswith(root.name) and target != name:
                out.append(Import(name, target, node.lineno, guarded))  # type: ignore[attr-defined]
    return out


def layer_of(module: str) -> int | None:
    """The layer index; None for infrastructure and the entry point."""
    if module in INFRASTRUCTURE:
        return None
    parts = module.split(".")
    if len(parts) >= 2 and parts[1] in LAYERS:
        return LAYERS[parts[1]]
    return None


def is_package_init(module: str, root: Path) -> bool:
    return (root.parent / Path(*module.split(".")) / "__init__.py").is_file()


def scan(root: Path) -> tuple[set[str], list[Import]]:
    files = sorted(root.rglob("*.py"))
    modules = {module_name(f, root) for f in files}
    return modules, [imp for f in files for imp in imports_of(f, root, modules)]


def layer_violations(root: Path) -> list[str]:
    """``importer (line n) imports imported`` for every import of a higher layer (or of
    the entry point). A package's ``__init__`` belongs to its layer, and may re-export
    its own modules."""
    _, imports = scan(root)
    bad = []
    for imp in imports:
        if imp.importer in ENTRY | INFRASTRUCTURE:
            continue
        if is_package_init(imp.importer, root) and imp.imported.startswith(imp.importer + "."):
            continue
        low, high = layer_of(imp.importer), layer_of(imp.imported)
        upward = low is not None and high is not None and high > low
        if upward or imp.imported in ENTRY:
            bad.append(f"{imp.importer} (line {imp.line}) imports {imp.imported}")
    return bad


def import_cycles(root: Path) -> list[list[str]]:
    """Strongly connected groups of modules (runtime imports), each of two or more."""
    modules, imports = scan(root)
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for imp in imports:
        if not imp.type_checking:
            graph[imp.importer].add(imp.imported)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    groups: list[list[str]] = []

    def visit(v: str) -> None:  # Tarjan
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                groups.append(sorted(group))

    for m in sorted(graph):
        if m not in index:
            visit(m)
    return groups


# ----------------------------------------------------------------------------- the tree


def test_layers_of_the_tree() -> None:
    assert layer_violations(ROOT) == []


def test_no_import_cycles_in_the_tree() -> None:
    assert import_cycles(ROOT) == []


def test_every_module_has_a_layer() -> None:
    modules, _ = scan(ROOT)
    homeless = [
        m
        for m in modules
        if layer_of(m) is None and m not in INFRASTRUCTURE | ENTRY and not is_package_init(m, ROOT)
    ]
    assert homeless == []


def test_outputs_reads_no_private_name_of_another_module() -> None:
    """report.py once took rerun_sink's private _geometry_from_run_dir."""
    found = []
    for path in (ROOT / "outputs").glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("tiltcli"):
                found += [
                    f"{path.name}: {a.name}" for a in node.names if a.name[:1] == "_" != a.name[1:2]
                ]
    assert found == []


# ----------------------------------------------------------------------------- the checker


def _tree(tmp_path: Path, files: dict[str, str]) -> Path:
    root = tmp_path / "tiltcli"
    for rel, text in {"__init__.py": "", "jit.py": "", **files}.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    for pkg in LAYERS:
        (root / pkg).mkdir(exist_ok=True)
        (root / pkg / "__init__.py").touch()
    return root


SYNTHETIC = {
    # upward imports: inside a function, relative, under TYPE_CHECKING
    "physics/aero.py": "def f():\n    import tiltcli.cli.main\n",
    "cli/main.py": "from tiltcli.physics import aero\nfrom tiltcli._runtime import jit\n",
    "sim/engine.py": "from . import engine2\nfrom ..outputs.plots import draw\n",
    "sim/engine2.py": "",
    "config/schema.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
    "    from tiltcli.sim import engine\n",
    # a cycle hidden in functions, and one that never runs (TYPE_CHECKING)
    "outputs/plots.py": "def draw():\n    from tiltcli.outputs import rerun_sink\n",
    "outputs/rerun_sink.py": "def g():\n    from tiltcli.outputs.report import x\n",
    "outputs/report.py": "from tiltcli.outputs.plots import draw\nx = 1\n",
    "outputs/typing_only.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
    "    from tiltcli.outputs import typing_back\n",
    "outputs/typing_back.py": "from tiltcli.outputs import typing_only\n",
}


def test_checker_catches_upward_imports(tmp_path: Path) -> None:
    assert layer_violations(_tree(tmp_path, SYNTHETIC)) == [
        "tiltcli.config.schema (line 3) imports tiltcli.sim.engine",
        "tiltcli.physics.aero (line 2) imports tiltcli.cli.main",
        "tiltcli.sim.engine (line 2) imports tiltcli.outputs.plots",
    ]


def test_checker_catches_a_cycle_hidden_in_functions(tmp_path: Path) -> None:
    assert import_cycles(_tree(tmp_path, SYNTHETIC)) == [
        ["tiltcli.cli.main", "tiltcli.physics.aero"],
        ["tiltcli.outputs.plots", "tiltcli.outputs.report", "tiltcli.outputs.rerun_sink"],
    ]


@pytest.mark.parametrize("module", ["tiltcli._version", "tiltcli._api_names", "tiltcli"])
def test_infrastructure_has_no_layer(module: str) -> None:
    assert layer_of(module) is None


def test_the_runtime_room_is_the_lowest_layer() -> None:
    assert layer_of("tiltcli._runtime.jit") == min(LAYERS.values())


# ------------------------------------------------------------------ module-level state

MUTATORS = {
    "append", "extend", "insert", "remove", "pop", "popitem", "clear", "update",
    "setdefault", "add", "discard", "appendleft", "extendleft", "sort", "reverse",
}  # fmt: skip


def module_state(path: Path) -> list[str]:
    """``module.NAME (line n): how`` for every module-level name that the module's code
    changes after import: rebound under ``global``, item-assigned or deleted, or given to
    a mutating method (``append``, ``update``, ...)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    names: set[str] = set()
    for stmt in tree.body:
        targets: list[ast.expr] = list(stmt.targets) if isinstance(stmt, ast.Assign) else []
        if isinstance(stmt, ast.AnnAssign | ast.AugAssign):
            targets = [stmt.target]
        names |= {t.id for t in targets if isinstance(t, ast.Name)}
    found = []
    for fn in ast.walk(tree):
        if not isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef):
            continue
        local = {a.arg for a in [*fn.args.args, *fn.args.kwonlyargs, *fn.args.posonlyargs]}
        for node in ast.walk(fn):
            how: str | None = None
            if isinstance(node, ast.Global):
                hits = [n for n in node.names if n in names]
                how = f"global {', '.join(hits)}" if hits else None
                name = hits[0] if hits else ""
            elif isinstance(node, ast.Subscript) and isinstance(node.ctx, ast.Store | ast.Del):
                name = node.value.id if isinstance(node.value, ast.Name) else ""
                how = "item assigned" if name in names and name not in local else None
            elif (
                isinstance(node, ast.Call)
                and isinstance(node.func, ast.Attribute)
                and node.func.attr in MUTATORS
                and isinstance(node.func.value, ast.Name)
            ):
                name = node.func.value.id
                how = f".{node.func.attr}()" if name in names and name not in local else None
            if how:
                found.append(f"{name} (line {getattr(node, 'lineno', 0)}): {how}")
    return found


def test_no_module_level_state_outside_the_runtime_room() -> None:
    """Caches, registries and memos are start-up machinery: they live in ``_runtime/``
    (where the process's compiled code and its caches are), so the layers are plain
    functions of their arguments and two calls in one process cannot see each other."""
    found = {
        module_name(path, ROOT): hits
        for path in sorted(ROOT.rglob("*.py"))
        if "_runtime" not in path.parts and (hits := module_state(path))
    }
    assert found == {}


def test_the_state_checker_sees_what_it_must(tmp_path: Path) -> None:
    path = tmp_path / "m.py"
    path.write_text(
        "MEMO = {}\nSEEN = []\nN = 0\nTABLE = {'a': 1}\n"
        "def f(x):\n    MEMO[x] = 1\n    SEEN.append(x)\n    return TABLE[x]\n"
        "def g():\n    global N\n    N += 1\n"
        "def h(SEEN):\n    SEEN.append(1)\n",
        encoding="utf-8",
    )
    assert module_state(path) == [
        "MEMO (line 6): item assigned",
        "SEEN (line 7): .append()",
        "N (line 10): global N",
    ]
