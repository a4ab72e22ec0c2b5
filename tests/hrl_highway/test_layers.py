"""The project's import graph: no cycles, and every import points down the layers of ``docs/architecture.md``.

The graph is read from the sources with :mod:`ast`, without importing anything: every ``import`` and
``from ... import`` of a project module, at module level and inside functions alike (a function-local import
runs too, only later). Imports under ``if TYPE_CHECKING:`` are left out: they never run. An import of a
package (``from hrl_highway.agents import NumpyPolicy``) is an edge to the package's ``__init__``; an imported
name that is a sub-module (``from hrl_highway import pipeline``) an edge to that sub-module.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from hrl_highway.envs import registry

REPO = Path(__file__).resolve().parents[2]
#: the source folder of each project package (``pyproject.toml``'s package-dir)
PACKAGE_DIRS = {"hrl_highway": "hrl_highway", "hrl_highway.envs": "envs", "hrl_highway.agents": "agents"}

#: layers, lowest first; a module may import its own layer and those below. A module is in the layer of the longest
#: name here that is the module itself or a package above it.
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    # the world: road, traffic, the ego car, the indicators, and what they are checked and driven with
    ("world", ("hrl_highway.envs.road", "hrl_highway.envs.traffic", "hrl_highway.envs.ego",
               "hrl_highway.envs.indicators", "hrl_highway.envs.validation", "hrl_highway.envs.policy_requests",
               "hrl_highway.envs.lane_change_safety", "hrl_highway.envs.controllers",
               "hrl_highway.envs.registry")),
    # the scenarios (gymnasium envs), which take policies as callables and open no files
    ("scenarios", ("hrl_highway.envs",)),
    # the policies: numpy inference of frozen networks and the policy store that loads their files
    ("policies", ("hrl_highway.agents.numpy_policy", "hrl_highway.agents.policy_store")),
    # the learners (SB3 / sb3-contrib algorithms, vectorised envs), independent of the pipeline
    ("learners", ("hrl_highway.agents",)),
    # training, evaluation, reporting: the profiles, the pipeline, the run folders and what reads them
    ("application", ("hrl_highway",)),
    # the command line
    ("cli", ("hrl_highway.cli",)),
)

#: the function-local imports of project modules, (importer, imported) -> why; each is a deliberate deferral of a
#: heavy import and says so in a comment (``deferred``) on its line or above its group of imports. Every other
#: project import is at module level, where the graph shows it.
DEFERRED_IMPORTS: dict[tuple[str, str], str] = {
    ("hrl_highway.config", "hrl_highway.agents"): "torch and SB3 only when a profile's hyperparameters are checked",
    ("hrl_highway.config", "hrl_highway.agents.semi_mdp"): "as above",
}


def _module_name(path: Path) -> str:
    for package, folder in PACKAGE_DIRS.items():
        root = REPO / folder
        if path.is_relative_to(root):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            return ".".join([package, *parts])
    raise ValueError(path)


def project_modules() -> dict[str, Path]:
    """Every module of the project's packages: dotted name -> source file."""
    modules = {}
    for folder in PACKAGE_DIRS.values():
        for path in sorted((REPO / folder).rglob("*.py")):
            modules[_module_name(path)] = path
    return modules


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _runtime_imports(tree: ast.AST):
    """The import statements that can run: every one in the tree but those under ``if TYPE_CHECKING:``."""
    stack = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        children = list(ast.iter_child_nodes(node))
        if isinstance(node, ast.If) and _is_type_checking(node):
            children = node.orelse
        stack.extend(children)


def _function_local(tree: ast.AST) -> set[int]:
    """The ``id`` of every import statement inside a function."""
    return {id(node) for function in ast.walk(tree) if isinstance(function, (ast.FunctionDef, ast.AsyncFunctionDef))
            for node in ast.walk(function) if isinstance(node, (ast.Import, ast.ImportFrom))}


def import_graph(local_only: bool = False) -> dict[str, dict[str, int]]:
    """importer -> {imported project module: line of the first such import}.

    :param local_only: only the imports inside functions
    """
    modules = project_modules()
    graph: dict[str, dict[str, int]] = {}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        edges: dict[str, int] = {}
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        local = _function_local(tree) if local_only else None
        for node in _runtime_imports(tree):
            if local is not None and id(node) not in local:
                continue
            targets = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            else:
                base = node.module or ""
                if node.level:
                    anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join([*anchor, *([base] if base else [])])
                for alias in node.names:
                    sub = f"{base}.{alias.name}"
                    targets.append(sub if sub in modules else base)
            for target in targets:
                while target and target not in modules:  # `import a.b.c` of a non-module: its nearest module
                    target = target.rpartition(".")[0]
                if target and target != name:
                    edges.setdefault(target, node.lineno)
        graph[name] = edges
    return graph


def layer(module: str) -> int:
    """Index in :data:`LAYERS` of a module: the layer naming it, else that of its longest named prefix."""
    best, best_length = None, -1
    for index, (_, names) in enumerate(LAYERS):
        for prefix in names:
            if (module == prefix or module.startswith(prefix + ".")) and len(prefix) > best_length:
                best, best_length = index, len(prefix)
    assert best is not None, f"module {module} is in no layer of LAYERS"
    return best


def find_cycle(graph: dict[str, dict[str, int]]) -> list[str] | None:
    """A cycle of the graph as ``[a, b, ..., a]``, or ``None`` if it is acyclic (depth-first search)."""
    state: dict[str, int] = {}  # 1 = on the current path, 2 = done
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for target in sorted(graph.get(node, {})):
            if state.get(target) == 1:
                return path[path.index(target):] + [target]
            if target not in state and (cycle := visit(target)) is not None:
                return cycle
        path.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (cycle := visit(node)) is not None:
            return cycle
    return None


def test_the_graph_reads_every_kind_of_import():
    """The reader sees module-level, function-local, relative and package imports (so a cycle cannot hide)."""
    graph = import_graph()
    assert "hrl_highway.envs.road" in graph["hrl_highway.envs.highway"]  # module level
    assert "hrl_highway.agents.maskable_a2c" in graph["hrl_highway.agents.semi_mdp"]  # relative
    assert "hrl_highway.agents.semi_mdp" in graph["hrl_highway.config"]  # inside a function
    assert "hrl_highway.envs" in graph["hrl_highway.config"]  # `import hrl_highway.envs`: the package
    assert "hrl_highway.figures" in graph["hrl_highway.report"]  # `from hrl_highway import figures`: the module
    assert "hrl_highway.envs.traffic" not in graph["hrl_highway.envs.road"]  # only under TYPE_CHECKING


def test_find_cycle_finds_one():
    assert find_cycle({"a": {"b": 1}, "b": {"c": 1}, "c": {"a": 1}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b": 1}, "b": {"c": 1}, "c": {}}) is None


def test_no_import_cycles():
    cycle = find_cycle(import_graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_imports_point_down_the_layers():
    upward = [
        f"{importer} (line {line}, layer {LAYERS[layer(importer)][0]}) imports {imported} "
        f"(layer {LAYERS[layer(imported)][0]})"
        for importer, edges in import_graph().items()
        for imported, line in edges.items()
        if layer(imported) > layer(importer)
    ]
    assert not upward, "imports that point up a layer:\n" + "\n".join(upward)


def test_function_local_imports_are_the_commented_deferrals():
    local = {(importer, imported): line for importer, edges in import_graph(local_only=True).items()
             for imported, line in edges.items()}
    assert sorted(local) == sorted(DEFERRED_IMPORTS), "function-local project imports changed: move the import to " \
        "module level, or add it to DEFERRED_IMPORTS with a `# deferred: why` comment beside it"
    modules = project_modules()
    for (importer, _), line in local.items():
        source = modules[importer].read_text(encoding="utf-8").splitlines()
        group = line - 1  # the import, the imports right above it and the line above those
        while group > 0 and source[group - 1].lstrip().startswith(("from ", "import ")):
            group -= 1
        text = "\n".join(source[max(group - 1, 0):line])
        assert "deferred" in text, f"{importer} line {line}: no `# deferred: why` comment on or above the import"


# ---------------------------------------------------------------------- the registry, the one table of stages
#: No module outside the registry (``hrl_highway.envs.registry``) branches on a stage's name or restates its tables.
#:
#: Read from the sources with :mod:`ast`, like ``test_layers``: a stage name (a key of ``registry.STAGES``) may not
#: be a string literal compared with anything (``==``, ``!=``, ``in``, ``not in``, also inside a tuple, list or set
#: literal), nor the prefix or suffix of a ``startswith`` / ``endswith`` / ``removeprefix`` / ``removesuffix``
#: (``stage.startswith("lane_change_")``), nor a key of a dict literal (a table keyed by stage); and no tuple, list
#: or set literal lists two stage names (a restated listing). Callers ask the stage's entry instead.
REGISTRY = "hrl_highway.envs.registry"
#: modules that name indicator subsets (``indicators.SUBSETS`` keys), three of which share a stage's name (the lane
#: changes' and the master's 26 indicators): module -> why they are not stage names there
SUBSET_MODULES: dict[str, str] = {
    "hrl_highway.envs.indicators": "defines the subsets (NETWORKS)",
    "hrl_highway.envs.highway": "the scenarios' default subsets, the 26 indicators ('master', 'master')",
}
NAMES = frozenset(registry.STAGES)
AFFIX_METHODS = {"startswith": str.startswith, "removeprefix": str.startswith,
                 "endswith": str.endswith, "removesuffix": str.endswith}


def _literals(node: ast.AST) -> list[str]:
    """The string constants of ``node``, or of the elements of a tuple / list / set literal."""
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return [node.value]
    if isinstance(node, ast.Tuple | ast.List | ast.Set):
        return [e.value for e in node.elts if isinstance(e, ast.Constant) and isinstance(e.value, str)]
    return []


def name_uses(source: str) -> list[tuple[int, str]]:
    """``(line, what)`` for every branch on, or table of, stage names in ``source``."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Compare):
            for operand in (node.left, *node.comparators):
                names = NAMES.intersection(_literals(operand))
                if names:
                    found.append((node.lineno, f"compares with {sorted(names)}"))
        elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
              and node.func.attr in AFFIX_METHODS and node.args):
            test = AFFIX_METHODS[node.func.attr]
            for affix in _literals(node.args[0]):
                if affix and any(test(name, affix) for name in NAMES):
                    found.append((node.lineno, f".{node.func.attr}({affix!r})"))
        elif isinstance(node, ast.Dict):
            names = NAMES.intersection(k.value for k in node.keys if isinstance(k, ast.Constant))
            if names:
                found.append((node.lineno, f"a dict keyed by {sorted(names)}"))
        elif isinstance(node, ast.Tuple | ast.List | ast.Set):
            names = [n for n in _literals(node) if n in NAMES]
            if len(names) >= 2:
                found.append((node.lineno, f"a literal listing {names}"))
    return found


@pytest.mark.parametrize("snippet", [
    'if stage == "master": pass',
    'x = "flat" != policy',
    'ok = name in ("lane_keeping_left", "other")',
    'if stage.name.startswith("lane_change_"): pass',
    'lane = name.removeprefix("lane_keeping_")',
    'ok = stage.endswith("_right")',
    'TABLE = {"lane_change_left": 1}',
    'ORDER = ("lane_keeping_right", "lane_change_right")',
])
def test_the_scan_finds_name_branches_and_tables(snippet):
    assert name_uses(snippet)


@pytest.mark.parametrize("snippet", [
    'if registry.STAGES[name].option_policy: pass',
    'x = policy == "hrl"',
    'path = run_dir / "flat" / "config.yaml"',
    'ok = name.startswith("road")',
    '"""lane_change_left and lane_change_right"""',
])
def test_the_scan_leaves_other_code_alone(snippet):
    assert not name_uses(snippet)


def test_no_module_outside_the_registry_branches_on_a_stage_name():
    found = {module: uses for module, path in project_modules().items() if module != REGISTRY
             if (uses := name_uses(path.read_text()))}
    for module in SUBSET_MODULES:  # their subset names only, nothing else named like a stage
        assert {what for _, what in found.pop(module, [])} <= {
            "a literal listing ['master', 'master']",
            "a literal listing ['lane_change_left', 'lane_change_right', 'master']"}, module
    assert not found, "ask the stage's registry entry (hrl_highway.envs.registry) instead:\n" + "\n".join(
        f"{module}:{line}: {what}" for module, uses in sorted(found.items()) for line, what in uses)
