"""The import graph of `tacdexgrasp/` and `app/`, read from the source with `ast` (nothing is
imported or executed): no import circles, the library knows nothing of the console, the
Episode does not import the simulator, and the console reaches the simulator only through
the rig factory (`tacdexgrasp.runtime.rigs`) and the Episode. The transitive rules (at the end)
follow every chain of imports: the controller and the recorder load no simulator, the library no
GUI, the object types and the metrics no simulator, and the Episode none but through the rig
factory's `build_rig`.

Each import is classified by where it stands: "module" (runs at import time), "typing"
(inside `if TYPE_CHECKING:`, never runs) or "deferred" (inside a function, runs when called).
A circle counts every kind: a typing-only import still ties the two modules together, and a
deferred import only hides a circle from the interpreter. A deferred import may close a
circle only when DEFERRED_IMPORTS lists it with the reason.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from functools import cache
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("tacdexgrasp", "app")

DEFERRED_IMPORTS: dict[tuple[str, str], str] = {}
"""(importer, imported) -> why a deferred import may close a circle. None is needed today."""

KNOWN_CIRCLES: set[frozenset[str]] = set()
"""Circles another change owns, each with an xfail test below (none today)."""


@dataclass(frozen=True)
class Import:
    importer: str
    target: str  # a module of the tree when it is one, else the name as written
    kind: str  # "module", "typing" or "deferred"
    line: int


def _module_files() -> dict[str, Path]:
    files = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            files[".".join(parts)] = path
    return files


def _is_type_checking(test: ast.expr) -> bool:
    if isinstance(test, ast.Name):
        return test.id == "TYPE_CHECKING"
    return isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"


def _imports_of(name: str, path: Path, modules: dict[str, Path]) -> list[Import]:
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    found: list[Import] = []

    def target_of(module: str, member: str | None) -> str:
        # `from a.b import c` imports the module a.b.c when there is one, else a name of a.b
        if member is not None and f"{module}.{member}" in modules:
            return f"{module}.{member}"
        return module

    def visit(node: ast.AST, kind: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.Import):
                found.extend(Import(name, a.name, kind, child.lineno) for a in child.names)
            elif isinstance(child, ast.ImportFrom):
                if child.level:
                    base = package[: len(package) - child.level + 1]
                    module = ".".join([*base, *([child.module] if child.module else [])])
                else:
                    module = child.module or ""
                for alias in child.names:
                    found.append(Import(name, target_of(module, alias.name), kind, child.lineno))
            elif isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda):
                visit(child, "deferred")
            elif isinstance(child, ast.If) and kind == "module" and _is_type_checking(child.test):
                for statement in child.body:
                    visit(ast.Module(body=[statement], type_ignores=[]), "typing")
                for statement in child.orelse:
                    visit(ast.Module(body=[statement], type_ignores=[]), kind)
            else:
                visit(child, kind)

    visit(ast.parse(path.read_text(), str(path)), "module")
    return found


@cache
def graph() -> tuple[dict[str, Path], tuple[Import, ...]]:
    modules = _module_files()
    imports = [i for n, p in modules.items() for i in _imports_of(n, p, modules)]
    return modules, tuple(imports)


def _within(target: str, prefix: str) -> bool:
    return target == prefix or target.startswith(prefix + ".")


def _circles(edges: set[tuple[str, str]]) -> list[frozenset[str]]:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    successors: dict[str, list[str]] = {}
    for a, b in sorted(edges):
        successors.setdefault(a, []).append(b)
        successors.setdefault(b, [])
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[frozenset[str]] = []
    for root in successors:
        if root in index:
            continue
        work = [(root, iter(successors[root]))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is None:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    component = set()
                    while True:
                        member = stack.pop()
                        on_stack.discard(member)
                        component.add(member)
                        if member == node:
                            break
                    if len(component) > 1:
                        found.append(frozenset(component))
            elif child not in index:
                index[child] = low[child] = len(index)
                stack.append(child)
                on_stack.add(child)
                work.append((child, iter(successors[child])))
            elif child in on_stack:
                low[node] = min(low[node], index[child])
    return found


def _circle_text(circle: frozenset[str], imports) -> str:
    lines = [
        f"  {i.importer} -> {i.target} ({i.kind}, line {i.line})"
        for i in imports
        if i.importer in circle and i.target in circle and i.importer != i.target
    ]
    return "circle among " + ", ".join(sorted(circle)) + ":\n" + "\n".join(lines)


def _all_circles() -> list[frozenset[str]]:
    modules, imports = graph()
    edges = {
        (i.importer, i.target)
        for i in imports
        if i.target in modules
        and i.target != i.importer
        and not (i.kind == "deferred" and (i.importer, i.target) in DEFERRED_IMPORTS)
    }
    return _circles(edges)


def test_the_walker_sees_the_tree():
    modules, imports = graph()
    assert {"tacdexgrasp.episode", "app.console.loop", "tacdexgrasp.sim.rig"} <= set(modules)
    kinds = {i.kind for i in imports if i.importer == "tacdexgrasp.episode.runner"}
    assert kinds >= {"module", "typing"}
    # `from app.console import actions` is an import of the module app.console.actions
    dispatch = {(i.target, i.kind) for i in imports if i.importer == "app.console.dispatch"}
    assert ("app.console.actions", "module") in dispatch
    assert ("tacdexgrasp.runtime.rigs", "deferred") in {
        (i.target, i.kind) for i in imports if i.importer == "app.console.replay"
    }
    assert _circles({("a", "b"), ("b", "c"), ("c", "a"), ("c", "d")}) == [
        frozenset({"a", "b", "c"})
    ]


def test_no_import_circles():
    _, imports = graph()
    circles = [c for c in _all_circles() if c not in KNOWN_CIRCLES]
    assert not circles, "\n".join(_circle_text(c, imports) for c in circles)


def test_listed_deferred_imports_still_exist():
    _, imports = graph()
    deferred = {(i.importer, i.target) for i in imports if i.kind == "deferred"}
    stale = set(DEFERRED_IMPORTS) - deferred
    assert not stale, f"DEFERRED_IMPORTS lists imports that are gone: {sorted(stale)}"


def test_the_library_imports_neither_the_console_nor_viser():
    _, imports = graph()
    bad = [
        f"{i.importer}:{i.line} imports {i.target} ({i.kind})"
        for i in imports
        if _within(i.importer, "tacdexgrasp")
        and (_within(i.target, "app") or _within(i.target, "viser"))
    ]
    assert not bad, "\n".join(bad)


def test_the_episode_does_not_import_the_simulator():
    _, imports = graph()
    bad = [
        f"{i.importer}:{i.line} imports {i.target} ({i.kind})"
        for i in imports
        if _within(i.importer, "tacdexgrasp.episode")
        and i.kind != "typing"
        and (_within(i.target, "tacdexgrasp.sim") or _within(i.target, "mujoco"))
    ]
    assert not bad, "\n".join(bad)


def test_the_console_reaches_the_simulator_only_through_the_rig_factory():
    _, imports = graph()
    bad = [
        f"{i.importer}:{i.line} imports {i.target} ({i.kind})"
        for i in imports
        if _within(i.importer, "app")
        and (_within(i.target, "tacdexgrasp.sim") or _within(i.target, "mujoco"))
    ]
    assert not bad, "\n".join(bad) + "\n(add what app needs to tacdexgrasp/runtime/rigs.py)"


def _names_episode(node: ast.expr) -> bool:
    if isinstance(node, ast.Name):
        return node.id in ("ep", "episode")
    return isinstance(node, ast.Attribute) and node.attr == "episode"


def _rig_reaches(path: Path) -> list[str]:
    """Reads of an episode's rig (`episode.rig`, `x.rig.<member>`, `rig.<member>`) in a file;
    `config.rig`, the rig kind's name, is not one."""
    found = []
    where = path.relative_to(ROOT)
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if not isinstance(node, ast.Attribute):
            continue
        if node.attr == "rig" and _names_episode(node.value):
            found.append(f"{where}:{node.lineno} reads episode.rig")
        elif isinstance(node.value, ast.Attribute) and node.value.attr == "rig":
            found.append(f"{where}:{node.lineno} reads .rig.{node.attr}")
        elif isinstance(node.value, ast.Name) and node.value.id == "rig":
            found.append(f"{where}:{node.lineno} reads rig.{node.attr}")
    return found


def test_the_console_reads_no_rig_past_the_episode():
    """app/ never touches `episode.rig` (its wrist, object, model or clock): Episode methods
    move the wrist and answer what the views need. Only the replay builds a rig of its own
    (for the recorded object's surface), through the factory and its ground truth."""
    modules, _ = graph()
    allowed = {"app/console/replay.py"}
    found = []
    for name, path in modules.items():
        if _within(name, "app") and str(path.relative_to(ROOT)) not in allowed:
            found += _rig_reaches(path)
    assert not found, "\n".join(found)
    replay = _rig_reaches(ROOT / "app/console/replay.py")
    assert all(r.split(" reads ")[1] in ("rig.truth", "rig.object_spec") for r in replay), replay


# -- transitive rules: what importing (or running) a module loads, through every module between
SIMULATOR = ("tacdexgrasp.sim", "mujoco")
GUI = ("app", "viser")

KNOWN_SIMULATOR_IMPORTS: dict[tuple[str, str], str] = {
    ("tacdexgrasp.recording.mapping", "tacdexgrasp.sim.tactile"): (
        "deferred: the default taxel grid of a recording without one is the simulated pad's"
    ),
}
"""(importer, imported) -> why this import into the simulator is tolerated for now; the
transitive rules below cut these edges and the stale check keeps the list honest."""


def _closure(start: str, kinds: frozenset[str], skip=frozenset()) -> dict[str, list[Import]]:
    """Every module `start` loads through imports of `kinds` (transitively, `skip` edges
    left out), each with the chain of imports that reaches it."""
    _, imports = graph()
    successors: dict[str, list[Import]] = {}
    for i in imports:
        if i.kind in kinds and i.importer != i.target and (i.importer, i.target) not in skip:
            successors.setdefault(i.importer, []).append(i)
    chains: dict[str, list[Import]] = {start: []}
    todo = [start]
    while todo:
        node = todo.pop(0)
        for i in successors.get(node, []):
            if i.target not in chains:
                chains[i.target] = [*chains[node], i]
                todo.append(i.target)
    return chains


def _reached(starts, kinds, banned, skip=frozenset()) -> list[str]:
    found = []
    for start in starts:
        for target, chain in _closure(start, frozenset(kinds), skip).items():
            if any(_within(target, b) for b in banned):
                steps = (f"{i.target} ({i.kind}, line {i.line})" for i in chain)
                found.append(" -> ".join([start, *steps]))
    return found


def _package(prefix: str) -> list[str]:
    modules, _ = graph()
    return [m for m in modules if _within(m, prefix)]


def test_the_controller_loads_no_simulator_even_when_it_runs():
    """Every control/ module, and everything it imports at any time (deferred included)."""
    bad = _reached(_package("tacdexgrasp.control"), ("module", "deferred"), SIMULATOR)
    assert not bad, "\n".join(bad)


def test_the_recorder_and_the_reader_load_no_simulator_when_imported():
    starts = [m for m in _package("tacdexgrasp.recording") if m != "tacdexgrasp.recording.perf"]
    bad = _reached(starts, ("module",), SIMULATOR)
    assert not bad, "\n".join(bad)
    _, imports = graph()
    direct = {
        (i.importer, i.target) for i in imports
        if _within(i.importer, "tacdexgrasp.recording") and i.importer in starts
        and any(_within(i.target, s) for s in SIMULATOR)
    }
    unlisted = direct - set(KNOWN_SIMULATOR_IMPORTS)
    assert not unlisted, f"the recorder reaches into the simulator: {sorted(unlisted)}"


RIG_FACTORY = "tacdexgrasp.runtime.rigs"
"""The one module through which the runtime reaches the simulator: `build_rig` imports the
MuJoCo rig (deferred) when a simulated rig is asked for."""


def _factory_edges() -> frozenset[tuple[str, str]]:
    """The rig factory's deferred imports into the simulator (the one legitimate path)."""
    _, imports = graph()
    return frozenset(
        (i.importer, i.target) for i in imports
        if i.importer == RIG_FACTORY and i.kind == "deferred"
        and any(_within(i.target, s) for s in SIMULATOR)
    )


def test_the_episode_loads_no_simulator_when_imported():
    bad = _reached(_package("tacdexgrasp.episode"), ("module",), SIMULATOR)
    assert not bad, "\n".join(bad)


def test_the_episode_reaches_the_simulator_only_through_the_rig_factory():
    """Everything the Episode may load at any time (deferred imports included): the simulator
    only through `rigs.build_rig` (its deferred import of the MuJoCo rig), nowhere else."""
    edges = _factory_edges()
    assert edges, "the rig factory no longer imports the simulator: update this rule"
    bad = _reached(_package("tacdexgrasp.episode"), ("module", "deferred"), SIMULATOR, skip=edges)
    assert not bad, "\n".join(bad)


def test_the_domain_types_and_metrics_load_no_simulator_even_when_they_run():
    """The object descriptions and catalogue (`tacdexgrasp.objects`), the physics numbers
    they check against and the metrics: no MuJoCo, through any chain of imports."""
    starts = [*_package("tacdexgrasp.objects"), "tacdexgrasp.core.physics_settings",
              "tacdexgrasp.runtime.metrics"]
    bad = _reached(starts, ("module", "deferred"), SIMULATOR)
    assert not bad, "\n".join(bad)
    assert not [m for m in _package("tacdexgrasp.sim") if m.endswith(".objects")]


def test_the_library_loads_no_gui_even_when_it_runs():
    """No tacdexgrasp module reaches app/ or viser through any chain of imports."""
    bad = _reached(_package("tacdexgrasp"), ("module", "deferred"), GUI)
    assert not bad, "\n".join(bad)


def test_a_console_command_flows_one_way():
    """loop -> dispatch -> actions -> session: the command handlers (and the status they read)
    never import the loop or its queue back, and the session knows neither its handlers nor
    the loop, so a command never bounces back into the loop (issue 28)."""
    upstream = {
        "app.console.actions": ("app.console.loop", "app.console.dispatch"),
        "app.console.status": ("app.console.loop", "app.console.dispatch", "app.console.actions"),
        "app.console.session": (
            "app.console.loop", "app.console.dispatch", "app.console.actions",
            "app.console.status",
        ),
    }
    bad = [
        line
        for start, banned in upstream.items()
        for line in _reached([start], ("module", "deferred", "typing"), banned)
    ]
    assert not bad, "\n".join(bad)


def test_the_backends_import_neither_the_emulators_nor_the_rig_factory():
    """backends/ sit below the rig factory (`tacdexgrasp.runtime.rigs`, which builds them) and below
    their test emulators (`tacdexgrasp.emulators`, which stand behind them): no arrow points
    up, through any chain of imports of any kind."""
    banned = ("tacdexgrasp.emulators", "tacdexgrasp.runtime.rigs")
    bad = _reached(_package("tacdexgrasp.backends"), ("module", "deferred", "typing"), banned)
    assert not bad, "\n".join(bad)
    assert _package("tacdexgrasp.emulators"), "the emulators have moved: update this rule"


def test_the_library_has_no_flat_modules():
    """Every library module lives in a package that names its layer (issue 28): nothing at
    the top of `tacdexgrasp/` but its `__init__.py`."""
    flat = sorted(p.name for p in (ROOT / "tacdexgrasp").glob("*.py") if p.name != "__init__.py")
    assert not flat, f"flat modules at the top of tacdexgrasp/: {flat}"


LOWER_LAYERS: dict[str, tuple[str, ...]] = {
    "tacdexgrasp.core": (),
    "tacdexgrasp.hand": ("tacdexgrasp.core",),
    "tacdexgrasp.objects": ("tacdexgrasp.core",),
}
"""The bottom layers and the only library packages each may load, at any time."""


def test_the_bottom_layers_import_only_what_lies_below_them():
    """core/ loads nothing else of the library, hand/ and objects/ only core/, through any
    chain of imports of any kind (deferred and typing included)."""
    modules, _ = graph()
    every_kind = frozenset({"module", "deferred", "typing"})
    bad = []
    for layer, below in LOWER_LAYERS.items():
        allowed = (layer, *below)
        for start in _package(layer):
            for target, chain in _closure(start, every_kind).items():
                if target in modules and not any(_within(target, a) for a in allowed):
                    bad.append(" -> ".join([start, *(i.target for i in chain)]))
    assert not bad, "\n".join(bad)
