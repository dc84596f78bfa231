"""The import graph of mjswarm/ and tuning/, built from the source with ``ast``: no circle.

Every import statement counts: at module level, inside functions (lazy imports) and under
``TYPE_CHECKING``. ``from a.b import c`` is an arrow to the module ``a.b.c`` if there is one, else
to ``a.b``. Importing a submodule runs its package's ``__init__`` too, but that is not an arrow
here (no ``__init__`` of these packages imports anything of its own package).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
PACKAGES = ("mjswarm", "tuning")
# The user commands: thin modules that run a command line (tuning/<command>.py).
ENTRY_POINTS = {
    f"tuning.{c}"
    for c in (
        "average",
        "single",
        "random",
        "tpe",
        "evaluate",
        "reproduce",
        "export",
        "table",
        "benchmark",
    )  # fmt: skip
} | {"mjswarm.play", "mjswarm.calibrate", "mjswarm.vehicle", "mjswarm.scenario.__main__",
     "mjswarm.export.__main__"}  # fmt: skip
# mjswarm's layers, lowest first: a module imports only from its own layer or a lower one. The
# foundation (errors, resources, stop, host, outputs) serves every layer; the CLI sits on top.
MJSWARM_LAYERS = (
    ("foundation", ("mjswarm", "mjswarm.errors", "mjswarm.resources", "mjswarm.stop",
                    "mjswarm.host", "mjswarm.outputs")),
    ("curves", ("mjswarm.curves",)),
    ("planner", ("mjswarm.atomica",)),
    ("scenario", ("mjswarm.scenario",)),
    ("flight", ("mjswarm.flight",)),
    ("review", ("mjswarm.review",)),
    ("mission", ("mjswarm.mission",)),
    ("export", ("mjswarm.export",)),
    ("cli", ("mjswarm.cli", "mjswarm.play", "mjswarm.calibrate", "mjswarm.vehicle",
             "mjswarm.scenario.__main__", "mjswarm.export.__main__")),
)  # fmt: skip


def module_files() -> dict[str, Path]:
    """Module name → source file, for every module of the packages."""
    out = {}
    for package in PACKAGES:
        for path in sorted((REPO / package).rglob("*.py")):
            parts = path.relative_to(REPO).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


def imports_of(name: str, path: Path, modules: set[str]) -> set[str]:
    """The project modules that ``name`` (source ``path``) imports, wherever the statement is."""
    is_package = path.name == "__init__.py"
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = name.split(".")
                anchor = anchor if is_package else anchor[:-1]
                anchor = anchor[: len(anchor) - (node.level - 1)]
                base = ".".join([*anchor, base] if base else anchor)
            named = [f"{base}.{alias.name}" for alias in node.names]
            targets = [t for t in named if t in modules]
            targets += [base] if len(targets) < len(named) else []
        else:
            continue
        for target in targets:
            while target and target not in modules:  # import a.b.c of a package a.b
                target = target.rpartition(".")[0]
            if target and target != name:
                found.add(target)
    return found


def graph() -> dict[str, set[str]]:
    """Module → the project modules it imports."""
    files = module_files()
    names = set(files)
    return {name: imports_of(name, path, names) for name, path in files.items()}


def cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """One circle (a → … → a) per strongly connected component of more than one module."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[list[str]] = []

    def visit(v: str) -> None:  # Tarjan's algorithm
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(edges[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                components.append(sorted(component))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return [circle_in(edges, set(c)) for c in components]


def circle_in(edges: dict[str, set[str]], component: set[str]) -> list[str]:
    """A shortest circle through the first module of ``component`` (breadth-first)."""
    start = min(component)
    parent: dict[str, str] = {}
    queue = [start]
    while queue:
        v = queue.pop(0)
        for w in sorted(edges[v] & component):
            if w == start:
                path = [v]
                while path[-1] != start:
                    path.append(parent[path[-1]])
                return [*reversed(path), start]
            if w not in parent:
                parent[w] = v
                queue.append(w)
    raise AssertionError(f"no circle in {component}")


def reachable(edges: dict[str, set[str]], start: str) -> set[str]:
    """Every module ``start`` imports, directly or not."""
    seen, todo = set(), [start]
    while todo:
        for w in edges[todo.pop()] - seen:
            seen.add(w)
            todo.append(w)
    return seen


def test_the_graph_sees_lazy_and_type_checking_imports():
    edges = graph()
    assert "tuning.campaign.loop" in edges["tuning.cli.campaign"]  # inside campaign_main
    assert "tuning.core.model" in edges["tuning.approaches.base"]  # under TYPE_CHECKING
    assert "tuning.campaign.confirm" in edges["tuning.campaign.loop"]  # from package import module


def test_the_cycle_finder_names_a_circle():
    edges = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert cycles(edges) == [["a", "b", "c", "a"]]


@pytest.mark.parametrize("package", ["tuning", "mjswarm"])
def test_no_import_circle(package):
    edges = graph()
    mine = {n: {t for t in e if t.split(".")[0] == package} for n, e in edges.items()
            if n.split(".")[0] == package}  # fmt: skip
    found = cycles(mine)
    assert not found, "import circles: " + "; ".join(" → ".join(c) for c in found)


def test_the_optimisation_core_imports_nothing_of_mjswarm():
    edges = graph()
    for name in sorted(n for n in edges if n.startswith("tuning.core")):
        bad = sorted(m for m in reachable(edges, name) if m.split(".")[0] == "mjswarm")
        assert not bad, f"{name} reaches {bad}"


def test_the_simulator_imports_nothing_of_tuning():
    edges = graph()
    for name in sorted(n for n in edges if n.startswith("mjswarm")):
        assert not [m for m in edges[name] if m.startswith("tuning")], name


def layer_of(name: str) -> int:
    """The index in MJSWARM_LAYERS of module ``name``: its longest matching prefix decides."""
    best, where = -1, -1
    for k, (_, prefixes) in enumerate(MJSWARM_LAYERS):
        for prefix in prefixes:
            if (name == prefix or name.startswith(prefix + ".")) and len(prefix) > best:
                best, where = len(prefix), k
    assert where >= 0, f"{name} is in no layer of MJSWARM_LAYERS"
    return where


def test_the_layer_map_places_modules_by_their_longest_prefix():
    names = [n for n, _ in MJSWARM_LAYERS]
    assert names[layer_of("mjswarm.scenario.schema")] == "scenario"
    assert names[layer_of("mjswarm.scenario.__main__")] == "cli"
    assert names[layer_of("mjswarm.errors")] == "foundation"
    assert names[layer_of("mjswarm.flight.disturbances.wind")] == "flight"


def test_every_mjswarm_module_is_in_a_layer_and_imports_no_higher_layer():
    edges = graph()
    names = [n for n, _ in MJSWARM_LAYERS]
    bad = []
    for name, targets in sorted(edges.items()):
        if not name.startswith("mjswarm"):
            continue
        for target in sorted(t for t in targets if t.startswith("mjswarm")):
            if layer_of(target) > layer_of(name):
                bad.append(f"{name} ({names[layer_of(name)]}) → {target} "
                           f"({names[layer_of(target)]})")  # fmt: skip
    assert not bad, "imports that run up a layer: " + "; ".join(bad)


def test_the_bernstein_algebra_knows_no_other_module():
    edges = graph()
    assert not [t for t in edges["mjswarm.curves.bernstein"] if t.startswith("mjswarm")]


CLI = ("tuning.cli", "mjswarm.cli")  # the command-line packages


@pytest.mark.parametrize("package", CLI)
def test_no_module_imports_a_command_line_module(package):
    edges = graph()
    for name, targets in sorted(edges.items()):
        if name in ENTRY_POINTS or any(name == c or name.startswith(c + ".") for c in CLI):
            continue  # a command line may use another's plumbing
        bad = sorted(t for t in targets if t == package or t.startswith(package + "."))
        assert not bad, f"{name} imports the command line module(s) {bad}"
