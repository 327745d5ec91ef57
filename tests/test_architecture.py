"""The package's shape: no import cycles, layers import only downwards, modules stay readable.

The layers are ``core`` < ``tasks`` < ``runner`` < ``experiments`` < ``pipeline``; the top-level
modules (``config``: profile names, seeds, folder checks; ``context``: the run context, the one
reader of the environment; ``provenance``: atomic writes and provenance records) are the foundation every layer uses and import no layer. The runner (jobs, keys, the
cache, claims, backends) is task-agnostic: it imports the foundation only, nothing of core or tasks.

Imports are read from the source (every ``import`` and ``from ... import``, at module level, inside
functions and inside ``if TYPE_CHECKING:`` blocks), so a cycle hidden in a function-level or a
type-checking import counts too.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE_DIR = Path(__file__).resolve().parents[1] / "latentpi_lite"
#: Each layer may import from the layers before it in this list (and from itself) ...
LAYERS = ("core", "tasks", "runner", "experiments", "pipeline")
#: ... except these, which may import the foundation and only these layers.
ONLY = {"runner": ()}
MAX_LINES = 520


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE_DIR.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def package_modules() -> dict[str, Path]:
    return {module_name(path): path for path in sorted(PACKAGE_DIR.rglob("*.py"))}


def imported_modules(path: Path, modules: dict[str, Path]) -> set[str]:
    """The package modules ``path`` imports (``from pkg import mod`` counts as importing ``pkg.mod``)."""
    this = module_name(path)
    package = this if path.name == "__init__.py" else this.rpartition(".")[0]
    found: set[str] = set()

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(package.split(".")[: len(package.split(".")) - node.level + 1] + ([base] if base else []))
            found.add(base)
            found.update(f"{base}.{alias.name}" for alias in node.names)
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(ast.parse(path.read_text(), filename=str(path)))
    return {name for name in found if name in modules and name != this}


def import_graph() -> dict[str, set[str]]:
    modules = package_modules()
    return {name: imported_modules(path, modules) for name, path in modules.items()}


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle as ``[a, b, ..., a]``, or None. Importing a package's ``__init__`` from its
    own submodule is not counted as a cycle when the ``__init__`` only re-exports (it runs first)."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for target in sorted(graph.get(node, ())):
            if node.startswith(target + "."):          # a submodule importing its own package
                continue
            if state.get(target) == 1:
                return stack[stack.index(target):] + [target]
            if state.get(target) is None and (cycle := visit(target)):
                return cycle
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if state.get(node) is None and (cycle := visit(node)):
            return cycle
    return None


def layer_of(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in LAYERS else None


def test_the_cycle_finder_finds_cycles():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None
    assert find_cycle({"p": {"p.x"}, "p.x": {"p"}}) is None          # package re-exporting its submodule


def test_there_is_no_import_cycle_in_the_package():
    cycle = find_cycle(import_graph())
    assert cycle is None, f"import cycle: {' -> '.join(cycle)}"


def upward_imports(graph: dict[str, set[str]]) -> list[str]:
    """``"a -> b"`` for every import of a higher layer (or, from the foundation, of any layer)."""
    upward = []
    for module, targets in graph.items():
        source = layer_of(module)
        for target in targets:
            destination = layer_of(target)
            if destination is None or target == "latentpi_lite":
                continue                                            # the foundation, or the package
            if source is None and module != "latentpi_lite.__main__":
                upward.append(f"{module} -> {target}")             # the foundation imports no layer
            elif source in ONLY and destination != source and destination not in ONLY[source]:
                upward.append(f"{module} -> {target}")
            elif source and LAYERS.index(destination) > LAYERS.index(source):
                upward.append(f"{module} -> {target}")
    return sorted(upward)


def test_the_layer_rule_flags_upward_imports():
    graph = {"latentpi_lite.core.model": {"latentpi_lite.tasks.letters", "latentpi_lite.config"},
             "latentpi_lite.experiments.x": {"latentpi_lite.runner.sweep", "latentpi_lite.pipeline.report"},
             "latentpi_lite.runner.sweep": {"latentpi_lite.core.model", "latentpi_lite.runner.jobs",
                                            "latentpi_lite.provenance"},
             "latentpi_lite.tasks.y": {"latentpi_lite.runner.jobs"},
             "latentpi_lite.config": {"latentpi_lite.core.model"}}
    assert upward_imports(graph) == ["latentpi_lite.config -> latentpi_lite.core.model",
                                     "latentpi_lite.core.model -> latentpi_lite.tasks.letters",
                                     "latentpi_lite.experiments.x -> latentpi_lite.pipeline.report",
                                     "latentpi_lite.runner.sweep -> latentpi_lite.core.model",
                                     "latentpi_lite.tasks.y -> latentpi_lite.runner.jobs"]


def test_layers_import_only_downwards():
    upward = upward_imports(import_graph())
    assert not upward, "imports from a higher layer: " + "; ".join(upward)


@pytest.mark.parametrize("module", sorted(package_modules()))
def test_no_module_is_over_the_size_a_reader_can_hold(module):
    n_lines = len(package_modules()[module].read_text().splitlines())
    assert n_lines <= MAX_LINES, f"{module}: {n_lines} lines (at most {MAX_LINES}: split it by job)"


# ------------------------------------------------------------------ every name has one home

REPO_DIR = PACKAGE_DIR.parent


def top_level_names(tree: ast.Module) -> tuple[set[str], set[str]]:
    """(names a module defines, package names it only imports) at module level, ``if``/``try`` blocks
    included."""
    defined: set[str] = set()
    imported: set[str] = set()

    def visit(statements) -> None:
        for node in statements:
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                defined.add(node.name)
            elif isinstance(node, (ast.Assign, ast.AnnAssign, ast.AugAssign)):
                targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                defined.update(n.id for t in targets for n in ast.walk(t) if isinstance(n, ast.Name))
            elif isinstance(node, ast.ImportFrom) and (node.level or (node.module or "").startswith("latentpi_lite")):
                imported.update(a.asname or a.name for a in node.names)
            elif isinstance(node, (ast.If, ast.Try, ast.With)):
                for block in ("body", "orelse", "finalbody"):
                    visit(getattr(node, block, []))
                for handler in getattr(node, "handlers", []):
                    visit(handler.body)

    visit(tree.body)
    return defined, imported - defined


def dunder_all(tree: ast.Module) -> list[str]:
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "__all__" for t in node.targets):
            return [elt.value for elt in node.value.elts]
    return []


def re_exports(source: str) -> list[str]:
    """The names a module's ``__all__`` lists that it does not define (it imports them: a facade)."""
    tree = ast.parse(source)
    defined, _ = top_level_names(tree)
    return [name for name in dunder_all(tree) if name not in defined]


def test_the_re_export_finder_finds_re_exports():
    facade = ("from latentpi_lite.runner.jobs import Job, job_key\n"
              "__all__ = ['Job', 'job_key', 'run_jobs']\n"
              "def run_jobs(jobs): ...\n")
    assert re_exports(facade) == ["Job", "job_key"]
    assert re_exports("import numpy as np\n__all__ = ['f']\ndef f(): ...\n") == []


def test_no_package_init_imports_anything():
    """A package's ``__init__.py`` is its docstring (and constants): callers import the submodule."""
    importing = [module_name(path) for path in sorted(PACKAGE_DIR.rglob("__init__.py"))
                 if any(isinstance(node, (ast.Import, ast.ImportFrom)) for node in ast.walk(ast.parse(path.read_text())))]
    assert not importing, f"package __init__ files that import (re-export façades?): {importing}"


def test_no_module_re_exports_names_it_imports():
    found = {module: names for module, path in package_modules().items() if (names := re_exports(path.read_text()))}
    assert not found, f"__all__ lists names the module only imports (import them from their home): {found}"


def module_homes(modules: dict[str, Path]) -> dict[str, tuple[set[str], set[str]]]:
    """module -> (its own names and submodules, the names it only imports)."""
    homes = {}
    for module, path in modules.items():
        defined, imported = top_level_names(ast.parse(path.read_text()))
        submodules = {name.rpartition(".")[2] for name in modules if name.rpartition(".")[0] == module}
        homes[module] = (defined | submodules, imported - submodules)
    return homes


def borrowed_names(source: str, homes: dict[str, tuple[set[str], set[str]]]) -> list[str]:
    """``alias.name`` uses in ``source`` where ``alias`` is a package module and ``name`` is not its
    own but one it imports from elsewhere (reached through a module that is not its home)."""
    tree = ast.parse(source)
    aliases: dict[str, str] = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and not node.level:
            for a in node.names:
                if f"{node.module}.{a.name}" in homes:
                    aliases[a.asname or a.name] = f"{node.module}.{a.name}"
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.asname and a.name in homes:
                    aliases[a.asname] = a.name
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases:
            module = aliases[node.value.id]
            own, imported = homes[module]
            if node.attr in imported and node.attr not in own:
                found.append(f"{node.value.id}.{node.attr} (line {node.lineno}: {module} imports it)")
    return found


def test_the_borrowed_name_finder_finds_names_reached_through_another_module():
    homes = {"latentpi_lite.runner.sweep": ({"run_jobs"}, {"Job", "logging"}),
             "latentpi_lite.runner.jobs": ({"Job"}, set())}
    source = ("from latentpi_lite.runner import jobs, sweep\n"
              "sweep.run_jobs([sweep.Job('x')], jobs.Job)\n")
    assert borrowed_names(source, homes) == ["sweep.Job (line 2: latentpi_lite.runner.sweep imports it)"]


def caller_sources() -> dict[str, str]:
    """Every Python source of the repository that imports the package: the package, tests, benchmarks,
    scripts, and the notebooks' code cells (shell and magic lines left out)."""
    import json

    sources = {}
    for folder in ("latentpi_lite", "tests", "benchmarks", "scripts"):
        for path in sorted((REPO_DIR / folder).rglob("*.py")):
            sources[str(path.relative_to(REPO_DIR))] = path.read_text()
    for path in sorted((REPO_DIR / "notebooks").glob("*.ipynb")):
        cells = json.loads(path.read_text())["cells"]
        code = "\n".join("".join(cell["source"]) for cell in cells if cell["cell_type"] == "code")
        sources[str(path.relative_to(REPO_DIR))] = "\n".join(
            line for line in code.splitlines() if not line.lstrip().startswith(("%", "!")))
    return sources


def test_every_name_is_used_from_its_home_module():
    homes = module_homes(package_modules())
    found = {where: names for where, source in caller_sources().items() if (names := borrowed_names(source, homes))}
    assert not found, f"names reached through a module that only imports them: {found}"
