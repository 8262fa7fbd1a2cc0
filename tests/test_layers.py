"""The layer order of docs/architecture.md, enforced on every import the code holds.

Every ``import`` and ``from ... import`` is read with :mod:`ast`, at module level and inside functions, through
pyproject's package-dir mapping (``focalad_rl.envs`` → ``envs/``, ``focalad_rl.algos`` → ``algos/``). A module
may import its own layer or a lower one, never a higher one, and the module graph has no cycle. An import inside
a function hides a dependency from the reader, so it is allowed only for an optional dependency
(:data:`OPTIONAL`). A module loaded by name (``importlib.import_module``) is an import too: only the CLI does
that (:data:`DISPATCHERS`), from tables this walk reads, so those modules join the graph like any other import.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest
import tomllib

ROOT = Path(__file__).resolve().parents[1]

#: Layers, lowest first. A module belongs to the first prefix it matches, longest prefix first.
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("contract", (
        "focalad_rl.scene", "focalad_rl.constants", "focalad_rl.action", "focalad_rl.episode_log", "focalad_rl.lane_relation",
        # plumbing with no domain knowledge: typed configs, run directories, devices, signals, DDP
        "focalad_rl.config", "focalad_rl.runs", "focalad_rl.run_logs", "focalad_rl.process_setup",
        "focalad_rl.signals",
        "focalad_rl.distributed",
    )),
    ("envs", ("focalad_rl.envs",)),
    ("learning", (
        "focalad_rl.data", "focalad_rl.model", "focalad_rl.losses", "focalad_rl.metrics",
        "focalad_rl.checkpoint",  # saves and loads models: beside them
    )),
    ("evaluation", ("focalad_rl.evaluation",)),
    ("algos", ("focalad_rl.algos",)),
    ("application", (
        "focalad_rl.report", "focalad_rl.commands", "focalad_rl.cli", "focalad_rl.launch",
        "focalad_rl.__main__",
    )),
)
# The package's own __init__ only carries the version; it sits with the contract.
ROOT_PACKAGE_LAYER = "contract"

#: Optional dependencies (dotted prefixes): not installed by default, so they are imported inside the function
#: that needs them and the rest of the project works without them.
OPTIONAL = (
    "ray",  # extra [distributed]
    "torchrl._comm.ray_runtime", "torchrl.collectors.distributed",  # torchrl's Ray backend, needs ray
    "tensorboard",  # extra [tensorboard]
)

#: Modules that load other modules by name (``importlib.import_module``), module → why. The names they load are
#: read from the module's own tables (:func:`_dispatched`) and join the import graph, so the layer and cycle checks
#: see them; a by-name import anywhere else fails.
DISPATCHERS: dict[str, str] = {
    "focalad_rl.cli": "loads the chosen subcommand's module (COMMANDS) and the launcher (LAUNCHER) only once a "
                      "subcommand runs, so `focalad-rl --help` reads no torch (0.05 s instead of 2-3 s)",
}

#: Modules whose function-level imports stay, module → why. An entry that no longer has one fails the test, so
#: this list only shrinks.
LAZY_ALLOWED: dict[str, str] = {}

#: Upward or cyclic edges that stay for now, each with the reason. Same rule: a stale entry fails.
EDGE_ALLOWED: dict[tuple[str, str], str] = {}


#: Mapped folders that ship in the wheel but are not imported by the package: scripts that `focalad-rl bench`
#: runs as their own processes, importing the package from outside as any user script does.
SCRIPTS_ONLY = ("focalad_rl.benchmarks",)


def _package_dirs() -> dict[str, Path]:
    mapping = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-dir"]
    return {package: ROOT / folder for package, folder in mapping.items() if package not in SCRIPTS_ONLY}


def _modules() -> dict[str, Path]:
    """Every module of the project by its import name (``focalad_rl.envs.base_env`` → envs/base_env.py)."""
    modules = {}
    for package, folder in _package_dirs().items():
        for path in folder.rglob("*.py"):
            parts = list(path.relative_to(folder).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            modules[".".join([package, *parts])] = path
    return modules


MODULES = _modules()


class _Imports(ast.NodeVisitor):
    """Collect (imported module, line, inside a function) for one module."""

    def __init__(self, module: str, is_package: bool) -> None:
        self.package = module if is_package else module.rpartition(".")[0]
        self.depth = 0
        self.found: list[tuple[str, int, bool]] = []
        self.by_name: list[int] = []  # lines of importlib.import_module / __import__ calls

    def visit_FunctionDef(self, node):
        self.depth += 1
        self.generic_visit(node)
        self.depth -= 1

    visit_AsyncFunctionDef = visit_FunctionDef
    visit_Lambda = visit_FunctionDef

    def visit_Call(self, node):
        func = node.func
        name = func.attr if isinstance(func, ast.Attribute) else func.id if isinstance(func, ast.Name) else ""
        if name in ("import_module", "__import__"):
            self.by_name.append(node.lineno)
        self.generic_visit(node)

    def visit_Import(self, node):
        for alias in node.names:
            self.found.append((alias.name, node.lineno, self.depth > 0))

    def visit_ImportFrom(self, node):
        if node.level:
            base = self.package.split(".")
            base = base[:len(base) - (node.level - 1)]
            source = ".".join(base + ([node.module] if node.module else []))
        else:
            source = node.module
        for alias in node.names:
            # `from pkg import submodule` depends on the submodule; `from pkg import name` on pkg itself
            target = f"{source}.{alias.name}"
            self.found.append((target if target in MODULES else source, node.lineno, self.depth > 0))


def _owner(name: str) -> str | None:
    """The project module an imported dotted name lives in (None for third-party)."""
    while name:
        if name in MODULES:
            return name
        name = name.rpartition(".")[0]
    return None


def _dispatched(path: Path) -> list[tuple[str, int]]:
    """(module name, line) of what the CLI loads by name: ``LAUNCHER = "..."`` and every ``Command("...", ...)``
    of its ``COMMANDS`` table."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "LAUNCHER" for t in node.targets):
            out.append((node.value.value, node.lineno))
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "Command":
            out.append((node.args[0].value, node.lineno))
    return out


def _imports() -> tuple[list[tuple[str, str, int, bool]], dict[str, list[int]]]:
    """(importer, imported name, line, inside a function) over the whole project, the by-name loads of
    :data:`DISPATCHERS` included (as module-level imports: their tables are); and every module's by-name calls."""
    out, by_name = [], {}
    for module, path in sorted(MODULES.items()):
        visitor = _Imports(module, path.name == "__init__.py")
        visitor.visit(ast.parse(path.read_text(), filename=str(path)))
        out.extend((module, name, line, in_function) for name, line, in_function in visitor.found)
        if visitor.by_name:
            by_name[module] = visitor.by_name
        if module in DISPATCHERS:
            out.extend((module, name, line, False) for name, line in _dispatched(path))
    return out, by_name


IMPORTS, BY_NAME = _imports()


def layer_of(module: str) -> int:
    if module == "focalad_rl":
        return [name for name, _ in LAYERS].index(ROOT_PACKAGE_LAYER)
    best = None
    for rank, (_, prefixes) in enumerate(LAYERS):
        for prefix in prefixes:
            if (module == prefix or module.startswith(prefix + ".")) and (best is None or len(prefix) > best[0]):
                best = (len(prefix), rank)
    if best is None:
        raise AssertionError(f"{module} belongs to no layer: add it to LAYERS in tests/test_layers.py")
    return best[1]


def _edges() -> dict[tuple[str, str], list[int]]:
    edges: dict[tuple[str, str], list[int]] = {}
    for module, name, line, _ in IMPORTS:
        target = _owner(name)
        if target is not None and target != module:
            edges.setdefault((module, target), []).append(line)
    return edges


EDGES = _edges()


def _where(module: str, lines: list[int]) -> str:
    return f"{MODULES[module].relative_to(ROOT)}:{','.join(map(str, lines))}"


def test_the_walk_sees_mapped_packages_and_function_level_imports():
    assert MODULES["focalad_rl.envs"] == ROOT / "envs" / "__init__.py"
    assert MODULES["focalad_rl.algos.finetune"] == ROOT / "algos" / "finetune.py"
    assert ("focalad_rl.run_logs", "tensorboard", True) in {(m, n, inside) for m, n, _, inside in IMPORTS}
    assert ("focalad_rl.cli", "focalad_rl.launch") in EDGES and ("focalad_rl.cli", "focalad_rl.commands.mine") in EDGES
    assert ("focalad_rl.envs.base_env", "focalad_rl.envs.placement") in EDGES  # `from pkg.module import name`
    assert ("focalad_rl.algos.sb3_baseline", "focalad_rl.envs.wrappers") in EDGES  # `from pkg import name`


def test_every_module_has_a_layer():
    for module in MODULES:
        layer_of(module)


def test_no_upward_import():
    bad = []
    for (source, target), lines in sorted(EDGES.items()):
        if layer_of(target) > layer_of(source) and (source, target) not in EDGE_ALLOWED:
            bad.append(f"{_where(source, lines)} ({LAYERS[layer_of(source)][0]}) imports {target} "
                       f"({LAYERS[layer_of(target)][0]})")
    assert not bad, "upward imports (a lower layer must not import a higher one):\n" + "\n".join(bad)


#: The model knows nothing of highway-env (it eats scene tensors) and metrics are pure functions of arrays:
#: these import only the contract layer and each other, never envs or data, although they share a layer.
PURE = ("focalad_rl.model", "focalad_rl.losses", "focalad_rl.metrics")


def _within(module: str, prefixes: tuple[str, ...]) -> bool:
    return any(module == p or module.startswith(p + ".") for p in prefixes)


def test_model_losses_and_metrics_import_only_the_contract():
    bad = [f"{_where(source, lines)} imports {target}" for (source, target), lines in sorted(EDGES.items())
           if _within(source, PURE) and not _within(target, PURE) and layer_of(target) != 0]
    assert not bad, "model/losses/metrics must depend on the contract only:\n" + "\n".join(bad)


def _cycles(edges) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    graph: dict[str, list[str]] = {}
    for source, target in edges:
        graph.setdefault(source, []).append(target)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for succ in graph.get(node, ()):
            if succ not in index:
                visit(succ)
                low[node] = min(low[node], low[succ])
            elif succ in on_stack:
                low[node] = min(low[node], index[succ])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return out


def test_no_import_cycle():
    edges = [edge for edge in EDGES if edge not in EDGE_ALLOWED]
    cycles = _cycles(edges)
    assert not cycles, "import cycles:\n" + "\n".join(" <-> ".join(c) for c in cycles)


def _optional(name: str) -> bool:
    return any(name == prefix or name.startswith(prefix + ".") for prefix in OPTIONAL)


def _lazy(module: str, name: str, in_function: bool) -> bool:
    """A function-level import that no rule allows by itself."""
    return in_function and not _optional(name)


def test_function_level_imports_are_for_optional_dependencies():
    bad = []
    for module, name, line, in_function in IMPORTS:
        if _lazy(module, name, in_function) and module not in LAZY_ALLOWED:
            bad.append(f"{_where(module, [line])} imports {name} inside a function")
    assert not bad, ("imports inside functions (move them to the top, or list an optional dependency in "
                     "OPTIONAL):\n" + "\n".join(bad))


def test_only_the_cli_loads_modules_by_name_and_they_exist():
    bad = [f"{_where(module, lines)} loads a module by name" for module, lines in sorted(BY_NAME.items())
           if module not in DISPATCHERS]
    assert not bad, "importlib.import_module outside DISPATCHERS (import it at the top instead):\n" + "\n".join(bad)
    loaded = [name for module, name, _, _ in IMPORTS if module in DISPATCHERS and name.startswith("focalad_rl")]
    assert len(loaded) > 5 and all(name in MODULES for name in loaded), \
        f"the CLI names modules that do not exist: {sorted(set(loaded) - set(MODULES))}"


def test_the_cli_help_reads_no_torch():
    """What the by-name loads are for: `focalad-rl --help` answers without importing torch."""
    code = ("import sys, contextlib, io\nfrom focalad_rl.cli import main\n"
            "with contextlib.redirect_stdout(io.StringIO()):\n    main(['--help'])\n"
            "print(sorted(m for m in ('torch', 'torchrl', 'numpy', 'gymnasium') if m in sys.modules))")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert res.stdout.split() == ["[]"], res.stdout + res.stderr


def test_allow_lists_hold_only_live_entries():
    lazy = {module for module, name, _, in_function in IMPORTS if _lazy(module, name, in_function)}
    assert not set(LAZY_ALLOWED) - lazy, f"stale LAZY_ALLOWED entries: {sorted(set(LAZY_ALLOWED) - lazy)}"
    assert not set(DISPATCHERS) - set(BY_NAME), f"stale DISPATCHERS entries: {sorted(set(DISPATCHERS) - set(BY_NAME))}"
    stale = [edge for edge in EDGE_ALLOWED if edge not in EDGES]
    assert not stale, f"stale EDGE_ALLOWED entries: {stale}"


def test_the_checker_catches_an_upward_import_and_a_cycle():
    assert layer_of("focalad_rl.envs.base_env") < layer_of("focalad_rl.algos.finetune")
    assert _cycles([("a", "b"), ("b", "c"), ("c", "a"), ("c", "d")]) == [["a", "b", "c"]]


#: The fast simulation is one subpackage behind one switch: outside it, only its public API is imported.
FAST = "focalad_rl.envs.fast"


def test_only_the_fast_layers_public_api_is_imported():
    bad = [f"{_where(source, lines)} imports {target}" for (source, target), lines in sorted(EDGES.items())
           if target.startswith(FAST + ".") and not _within(source, (FAST,))]
    assert not bad, f"import {FAST} (its __init__), not its modules:\n" + "\n".join(bad)
    assert "fast" not in {path.stem.partition("_")[0] for path in (ROOT / "envs").glob("*.py")}, \
        "fast-layer modules belong in envs/fast/"
    # behind one switch: only the env that reads config["fast_simulation"] imports the fast layer at all, and
    # the maker of highway-env's own envs played as they ship (envs/stock.make_native's fast_simulation)
    users = {source for source, target in EDGES if (target == FAST or target.startswith(FAST + "."))
             and not _within(source, (FAST,))}
    assert users == {"focalad_rl.envs.base_env", "focalad_rl.envs.stock"}, \
        f"{FAST} is imported outside base_env and stock: {sorted(users)}"


@pytest.mark.parametrize("name", ["focalad_rl.envs", "focalad_rl.algos"])
def test_mapped_packages_are_never_top_level(name):
    short = name.rpartition(".")[2]
    bad = [f"{_where(m, [line])}" for m, imported, line, _ in IMPORTS
           if imported == short or imported.startswith(short + ".")]
    assert not bad, f"import {short} (not {name}): " + ", ".join(bad)
