"""The package's imports point down the layers, with no cycle between modules.

Every module of ``haptic_gym`` is parsed (``ast``, nothing is executed) and every import of a
``haptic_gym`` module is an edge, wherever it stands: at the top, inside a function (a lazy
import still makes a dependency) or under ``if TYPE_CHECKING``. Three kinds of edge are read:

* ``import``: ``import a.b`` and ``from a import b`` statements, relative ones resolved;
* ``string``: a module named in a string literal: ``importlib.import_module("a.b")``,
  ``__import__("a.b")``, ``load_attr("a.b:name", ...)``, and any literal that is a whole
  ``"haptic_gym.a.b:name"`` reference (Gymnasium entry points, episode-function specs);
* ``parent``: importing ``a.b.c`` executes ``a/__init__.py`` and ``a/b/__init__.py`` first, so
  every module has an edge to its parent package.

The layers are :data:`LAYERS`, the table in ``docs/architecture.md``. The checks:

1. every module is in a layer, and a package lives in one layer (the table names top-level
   modules and packages only);
2. an import points to the module's own layer or a lower one; within a layer, a module imports
   only its own package unless the pair is in :data:`SAME_LAYER_ALLOWED` with a reason;
3. what a module *executes* when imported (its import-time closure: module-level imports and
   ``import_module`` calls, its parent packages' ``__init__``, and theirs, transitively) stays
   at its layer or below, apart from the :data:`AMBIENT` modules every import runs (the root
   package and the env registration it does); so an eager import added to
   ``envs/__init__.py`` that would make the numpy-only ``passivity`` load MuJoCo is named;
4. no set of modules imports each other in a ring;
5. ``import haptic_gym.passivity`` in a fresh interpreter with MuJoCo, Gymnasium, numba and
   scipy blocked imports and runs every built-in PC with numpy alone, and loads no
   ``haptic_gym`` module outside its import-time closure.
"""

from __future__ import annotations

import ast
import json
import re
import subprocess
import sys
import textwrap
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import pytest

PACKAGE = "haptic_gym"
ROOT = Path(__file__).resolve().parents[1] / PACKAGE

#: The layers, lowest first: ``(name, modules)``. Each entry is the root package (matched by
#: its exact name only) or a top-level module or package of it, which holds everything below
#: it: a package lives in one layer.
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    # leaf utilities: import nothing of the package
    ("utilities", ("haptic_gym.validation", "haptic_gym.plots", "haptic_gym.provenance")),
    ("passivity", ("haptic_gym.passivity",)),
    # the wall, the hand and the teleoperation channel: plain models, import nothing of the package
    ("world", ("haptic_gym.world",)),
    # the Delta and the slider: kinematics, actuators, options, MuJoCo models (the hand's type
    # only under TYPE_CHECKING)
    ("device", ("haptic_gym.device",)),
    ("loop", ("haptic_gym.loop",)),
    # pure functions of a trace: read the trace schema's tolerances
    ("metrics", ("haptic_gym.metrics",)),
    ("envs", ("haptic_gym.envs", "haptic_gym")),
    ("wrappers", ("haptic_gym.wrappers", "haptic_gym.video")),
    ("operators", ("haptic_gym.operators",)),
    ("scenarios", ("haptic_gym.scenarios",)),
    # the paper's experiments: runs and measures over the paper's scenarios
    ("experiments", ("haptic_gym.experiments",)),
    # what any study runs on: episode, worker pool, Ray, results file, versions
    ("harness", ("haptic_gym.harness",)),
    # studies over scenarios on the harness: the leaderboard; convergence, analytic, Z-width
    ("studies", ("haptic_gym.leaderboard", "haptic_gym.studies")),
    ("cli", ("haptic_gym.cli", "haptic_gym.__main__", "haptic_gym.bench", "haptic_gym.tables")),
)

#: Imports between two packages (or top-level modules) of one layer, ``(importer, imported)``
#: as named in :data:`LAYERS`, each with why it is there. Any other same-layer import from
#: one of them to another fails.
SAME_LAYER_ALLOWED: dict[tuple[str, str], str] = {
    ("haptic_gym", "haptic_gym.envs"): (
        "importing haptic_gym registers HapticWall-v0 and HapticSlider-v0 (Gymnasium 1.x has "
        "no plugin entry points); it calls haptic_gym.envs.register_envs, which names the env "
        "classes by string and imports none of them"
    ),
    ("haptic_gym.__main__", "haptic_gym.cli"): (
        "`python -m haptic_gym` is the haptic-gym command: it calls haptic_gym.cli.main"
    ),
    ("haptic_gym.cli", "haptic_gym.bench"): (
        "`haptic-gym bench controllers` prints haptic_gym.bench.bench_controllers' table"
    ),
    ("haptic_gym.cli", "haptic_gym.tables"): (
        "`haptic-gym tables` rewrites the README's blocks with haptic_gym.tables"
    ),
    ("haptic_gym.tables", "haptic_gym.bench"): (
        "the README's controller-benchmark block is haptic_gym.bench's table, run on request"
    ),
    ("haptic_gym.studies", "haptic_gym.leaderboard"): (
        "the stress study (studies/stress) scores its learned operators on a leaderboard run "
        "of a suite it writes, with the reference suite's cells, scoring and field"
    ),
}

#: Modules that every import of a ``haptic_gym`` module executes, whatever its layer, with
#: why. Check 3 lets them be in any module's import-time closure but walks on through them,
#: so what *they* import at import time is held to the importing module's layer.
AMBIENT: dict[str, str] = {
    "haptic_gym": "the root package: Python runs it before any haptic_gym.* module",
    "haptic_gym.envs": (
        "the root registers the env ids when Gymnasium is installed; envs/__init__.py holds the "
        "ids and register_envs only and must import nothing at import time"
    ),
}

#: Import edges that close a known cycle, ``(importer, imported)``, each with the fix that
#: removes it; nothing may be added here. (Empty: the loop package's ring ended when
#: ``RunStats`` moved to ``loop/stats.py``.)
KNOWN_CYCLE_EDGES: frozenset[tuple[str, str]] = frozenset()

#: Top-level modules the passivity package must import without (check 5).
NOT_FOR_PASSIVITY = ("mujoco", "gymnasium", "numba", "scipy", "matplotlib", "tqdm", "torch")


@dataclass(frozen=True)
class Edge:
    """One import: ``importer`` (its line ``line``) imports module ``imported``.

    Attributes:
        kind: ``"import"`` (a statement), ``"string"`` (a module named in a string) or
            ``"parent"`` (the importer's parent package, run before it).
        eager: Whether it runs when the importer is imported (module level, not inside a
            function, a class body counts, not under ``if TYPE_CHECKING``).
    """

    importer: str
    imported: str
    line: int
    kind: str = "import"
    eager: bool = True

    def __str__(self) -> str:
        how = {"import": "imports", "string": "names (string)", "parent": "runs parent"}
        return f"{self.importer} (line {self.line}) {how[self.kind]} {self.imported}"


def package_sources(root: Path = ROOT, package: str = PACKAGE) -> dict[str, str]:
    """``{dotted module name: source}`` of every ``.py`` file under ``root``."""
    out = {}
    for f in sorted(root.rglob("*.py")):
        parts = [package, *f.relative_to(root).with_suffix("").parts]
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = f.read_text(encoding="utf-8")
    return out


def _resolve(name: str, modules: Iterable[str]) -> str | None:
    """The module a dotted name lives in (``a.b.func`` -> ``a.b``), or ``None`` (outside)."""
    known = set(modules)
    while name and name not in known:
        name = name.rpartition(".")[0]
    return name or None


#: Calls whose first argument (a string literal) names a module, or ``"module:attr"``.
_STRING_IMPORT_CALLS = {"import_module", "__import__", "load_attr"}
#: A string literal that is a whole ``"module:attr"`` reference into the package.
_SPEC = r"^{pkg}(\.[A-Za-z_]\w*)*:[A-Za-z_][\w.]*$"


def _call_name(node: ast.Call) -> str:
    f = node.func
    return f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else ""


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _walk(tree: ast.AST) -> Iterable[tuple[ast.AST, bool]]:
    """Every node with whether it runs at import time (not in a function, not TYPE_CHECKING)."""
    stack: list[tuple[ast.AST, bool]] = [(tree, True)]
    while stack:
        node, eager = stack.pop()
        yield node, eager
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda):
            # the decorators run at definition; the body (and, here, all else) does not
            run_now = getattr(node, "decorator_list", [])
            for child in ast.iter_child_nodes(node):
                stack.append((child, eager and any(child is d for d in run_now)))
        elif isinstance(node, ast.If) and _is_type_checking(node.test):
            stack += [(c, False) for c in node.body] + [(c, eager) for c in node.orelse]
            stack.append((node.test, eager))
        else:
            stack += [(c, eager) for c in ast.iter_child_nodes(node)]


def import_edges(sources: Mapping[str, str], package: str = PACKAGE) -> list[Edge]:
    """Every import of a module of ``package`` by a module of ``sources``, at any depth.

    ``from p import name`` is an edge to ``p.name`` when that is a module, else to ``p``.
    Relative imports are resolved against the importer's package. String imports and the
    parent-package edge are included (see the module docstring).
    """
    spec = re.compile(_SPEC.format(pkg=re.escape(package)))
    edges = []
    for mod, src in sources.items():
        is_pkg = mod == package or any(m.startswith(mod + ".") for m in sources)
        here = mod if is_pkg else mod.rpartition(".")[0]
        if mod != package:
            parent = mod.rpartition(".")[0]
            edges.append(Edge(mod, _resolve(parent, sources) or package, 0, "parent"))
        for node, eager in _walk(ast.parse(src, filename=mod)):
            targets: list[str] = []
            kind = "import"
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = here.split(".")[: len(here.split(".")) - node.level + 1]
                    base = ".".join([*up, base] if base else up)
                targets = [
                    f"{base}.{a.name}" if f"{base}.{a.name}" in sources else base
                    for a in node.names
                ]
            elif isinstance(node, ast.Call) and _call_name(node) in _STRING_IMPORT_CALLS:
                arg = node.args[0] if node.args else None
                if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
                    kind = "string"
                    targets = [arg.value.partition(":")[0]]
                    # load_attr resolves its spec when called, not at import
                    eager = eager and _call_name(node) != "load_attr"
            elif isinstance(node, ast.Constant) and isinstance(node.value, str):
                if spec.match(node.value):
                    kind, eager = "string", False  # a reference, loaded when it is used
                    targets = [node.value.partition(":")[0]]
            for t in targets:
                if t != package and not t.startswith(package + "."):
                    continue
                target = _resolve(t, sources)
                if target is not None and target != mod:
                    edges.append(Edge(mod, target, getattr(node, "lineno", 0), kind, eager))
    # one edge per statement and target; a literal also seen as a call's argument once
    seen: dict[tuple[str, str, int], Edge] = {}
    for e in edges:
        k = (e.importer, e.imported, e.line)
        if k not in seen or (e.eager and not seen[k].eager):
            seen[k] = e
    return list(seen.values())


def unit_of(module: str, layers=LAYERS, package: str = PACKAGE) -> tuple[int, str]:
    """``(layer index, entry)`` of the :data:`LAYERS` entry that holds ``module``.

    Raises:
        KeyError: for a module no entry covers (it must be added to the table).
    """
    best, best_len = None, -1
    for i, (_name, mods) in enumerate(layers):
        for m in mods:
            hit = module == m or (m != package and module.startswith(m + "."))
            if hit and len(m) > best_len:
                best, best_len = (i, m), len(m)
    if best is None:
        raise KeyError(f"{module} is in no layer: add it to LAYERS (and docs/architecture.md)")
    return best


def layer_of(module: str, layers=LAYERS, package: str = PACKAGE) -> int:
    """Index in ``layers`` of the entry that names ``module`` or its package."""
    return unit_of(module, layers, package)[0]


def upward_imports(
    edges: Iterable[Edge],
    layers=LAYERS,
    allowed: Mapping[tuple[str, str], str] = SAME_LAYER_ALLOWED,
    package: str = PACKAGE,
) -> list[str]:
    """One line per import to a higher layer, or to another package of the same layer that
    ``allowed`` does not list. Parent edges are left to :func:`eager_violations`."""
    bad = []
    for e in edges:
        if e.kind == "parent":
            continue
        (lo, a), (hi, b) = (
            unit_of(e.importer, layers, package),
            unit_of(e.imported, layers, package),
        )
        if hi > lo:
            bad.append(f"{e}: layer {layers[lo][0]!r} may not import layer {layers[hi][0]!r}")
        elif hi == lo and a != b and (a, b) not in allowed:
            bad.append(
                f"{e}: {a} and {b} are both in layer {layers[lo][0]!r}; list the pair in "
                "SAME_LAYER_ALLOWED with a reason, or move one of them"
            )
    return bad


def eager_closure(edges: Iterable[Edge], module: str) -> dict[str, list[Edge]]:
    """Every module importing ``module`` executes, with the chain of edges that runs it."""
    graph: dict[str, list[Edge]] = {}
    for e in edges:
        if e.eager:
            graph.setdefault(e.importer, []).append(e)
    paths: dict[str, list[Edge]] = {module: []}
    frontier = [module]
    while frontier:
        nxt = []
        for v in frontier:
            for e in sorted(graph.get(v, ()), key=lambda e: (e.imported, e.line)):
                if e.imported not in paths:
                    paths[e.imported] = [*paths[v], e]
                    nxt.append(e.imported)
        frontier = nxt
    return paths


def eager_violations(
    edges: Iterable[Edge],
    layers=LAYERS,
    ambient: Mapping[str, str] = AMBIENT,
    package: str = PACKAGE,
) -> list[str]:
    """One line per module whose import executes a module of a higher layer (through its
    parent packages' ``__init__`` too): the nearest such module with the chain that runs it,
    then the others. ``ambient`` modules are allowed in any closure, and walked through."""
    edges = list(edges)
    modules = {e.importer for e in edges} | {e.imported for e in edges}
    bad = []
    for mod in sorted(modules):
        lo = layer_of(mod, layers, package)
        above = [
            (other, path)
            for other, path in eager_closure(edges, mod).items()  # nearest first
            if other not in ambient and layer_of(other, layers, package) > lo
        ]
        if not above:
            continue
        other, path = above[0]
        chain = " -> ".join(str(e) for e in path)
        hi = layers[layer_of(other, layers, package)][0]
        line = f"importing {mod} (layer {layers[lo][0]!r}) runs {other} (layer {hi!r}): {chain}"
        if len(above) > 1:
            line += f"; and {', '.join(sorted(o for o, _ in above[1:]))}"
        bad.append(line)
    return bad


def cycles(edges: Iterable[Edge]) -> list[list[Edge]]:
    """One import ring per strongly connected set of modules (Tarjan), as its edges.

    Parent edges are left out: a package's ``__init__`` importing its own modules is the
    normal shape of a package, not a ring.
    """
    graph: dict[str, dict[str, Edge]] = {}
    for e in edges:
        if e.kind == "parent":
            continue
        graph.setdefault(e.importer, {}).setdefault(e.imported, e)
        graph.setdefault(e.imported, {})
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    comps: list[set[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                on.discard(w)
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1:
                comps.append(comp)

    for v in sorted(graph):
        if v not in index:
            visit(v)

    rings = []
    for comp in comps:  # a shortest ring through the component's first module (BFS)
        start = min(comp)
        prev: dict[str, Edge] = {}
        frontier = [start]
        found = None
        while frontier and found is None:
            nxt = []
            for v in frontier:
                for w, e in sorted(graph[v].items()):
                    if w not in comp:
                        continue
                    if w == start:
                        found = e
                        break
                    if w not in prev:
                        prev[w] = e
                        nxt.append(w)
                if found is not None:
                    break
            frontier = nxt
        ring = [found]
        while ring[0].importer != start:
            ring.insert(0, prev[ring[0].importer])
        rings.append(ring)
    return rings


# ------------------------------------------------------------------------ the package
@pytest.fixture(scope="module")
def sources() -> dict[str, str]:
    return package_sources()


@pytest.fixture(scope="module")
def edges(sources) -> list[Edge]:
    return import_edges(sources)


def test_every_module_is_in_a_layer(sources):
    missing = []
    for mod in sources:
        try:
            layer_of(mod)
        except KeyError as exc:
            missing.append(exc.args[0])
    assert not missing, "\n".join(missing)


def test_a_package_lives_in_one_layer(sources):
    """Entries are top-level modules or packages that exist: no sub-module of a package sits
    in another layer than its package (``operators/cli.py`` did, importing upward)."""
    for _name, mods in LAYERS:
        for m in mods:
            assert m == PACKAGE or m.count(".") == 1, f"{m}: a layer entry must be top-level"
            assert m in sources, f"{m} is in LAYERS but not in the package"


def test_imports_point_down_the_layers(edges):
    bad = upward_imports(edges)
    assert not bad, "imports to a higher layer or across one layer:\n" + "\n".join(bad)


def test_same_layer_allowlist_is_used_and_explained(edges):
    """Every allowed pair is in one layer, has a reason, and still exists (it only shrinks)."""
    present = {
        (unit_of(e.importer)[1], unit_of(e.imported)[1]) for e in edges if e.kind != "parent"
    }
    for (a, b), why in SAME_LAYER_ALLOWED.items():
        assert unit_of(a)[0] == unit_of(b)[0], f"{a}, {b}: not one layer, remove the entry"
        assert len(why.split()) >= 5, f"{a} -> {b}: give a reason"
        assert (a, b) in present, f"{a} -> {b} no longer imports: remove it from the allowlist"


def test_importing_a_module_runs_nothing_above_its_layer(edges):
    bad = eager_violations(edges)
    assert not bad, "import-time loads above the importer's layer:\n" + "\n".join(bad)


def test_ambient_modules_import_nothing_else_at_import_time(edges):
    """What every import runs stays small: the root and the env registration only."""
    for e in edges:
        if e.importer in AMBIENT and e.eager and e.kind != "parent":
            assert e.imported in AMBIENT, f"{e}: every haptic_gym import would run it"


def test_no_import_cycle(edges):
    kept = [e for e in edges if (e.importer, e.imported) not in KNOWN_CYCLE_EDGES]
    rings = cycles(kept)
    assert not rings, "import cycles:\n" + "\n".join(
        " -> ".join(str(e) for e in ring) for ring in rings
    )


def test_known_cycle_edges_still_exist(edges):
    """An allowed edge that is gone must leave the list (it only shrinks)."""
    present = {(e.importer, e.imported) for e in edges}
    stale = sorted(KNOWN_CYCLE_EDGES - present)
    assert not stale, f"remove these from KNOWN_CYCLE_EDGES, they no longer exist: {stale}"


def test_layer_table_is_in_the_docs():
    doc = (ROOT.parent / "docs" / "architecture.md").read_text(encoding="utf-8")
    for name, mods in LAYERS:
        assert f"| {name} |" in doc, f"layer {name!r} missing from docs/architecture.md"
        for m in mods:
            assert f"`{m}`" in doc, f"{m} (layer {name!r}) missing from docs/architecture.md"


# ------------------------------------------------------------ passivity with numpy alone
_BLOCKED_RUN = """
import importlib.abc, json, sys

BLOCKED = set(sys.argv[1].split(","))


class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.partition(".")[0] in BLOCKED:
            raise ModuleNotFoundError(f"blocked for this test: {name}", name=name)
        return None


if BLOCKED != {""}:
    sys.meta_path.insert(0, Block())
import numpy as np

import haptic_gym.passivity as p

f_ref, v, f_max = np.array([2.0, -1.0, 0.5]), np.array([0.05, 0.02, -0.01]), np.full(3, 5.0)
for name in p.list_controllers():
    pc = p.make_controller(name)
    pc.reset()
    for _ in range(3):
        pc.step(f_ref, v, f_max)
print(json.dumps(sorted(sys.modules)))
"""


def _modules_loaded(blocked: Iterable[str]) -> list[str]:
    out = subprocess.run(
        [sys.executable, "-c", _BLOCKED_RUN, ",".join(blocked)],
        cwd=ROOT.parent,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.splitlines()[-1])


def test_passivity_imports_and_steps_with_numpy_alone(edges):
    """MuJoCo, Gymnasium, numba and scipy blocked by a meta-path finder: the PCs still import
    and step, and only modules of passivity's import-time closure are loaded."""
    loaded = _modules_loaded(NOT_FOR_PASSIVITY)
    ours = {m for m in loaded if m == PACKAGE or m.startswith(PACKAGE + ".")}
    declared = set(eager_closure(edges, "haptic_gym.passivity"))
    assert ours <= declared, f"loaded beyond the static closure: {sorted(ours - declared)}"
    assert all(layer_of(m) <= layer_of("haptic_gym.passivity") for m in ours - set(AMBIENT))


def test_passivity_does_not_load_mujoco_when_it_is_installed(edges):
    """Unblocked, importing the PCs loads the root (which registers the envs with Gymnasium)
    but no MuJoCo and no module outside passivity's import-time closure."""
    loaded = _modules_loaded([])
    assert "mujoco" not in loaded
    ours = {m for m in loaded if m == PACKAGE or m.startswith(PACKAGE + ".")}
    declared = set(eager_closure(edges, "haptic_gym.passivity"))
    assert ours <= declared, f"loaded beyond the static closure: {sorted(ours - declared)}"


# ------------------------------------------------------------------------ the checker
TOY_LAYERS = (("low", ("pkg.low",)), ("high", ("pkg.high", "pkg")))


def test_checker_names_a_lazy_upward_import():
    src = {
        "pkg": "",
        "pkg.low": "def f():\n    from pkg.high import g\n    return g\n",
        "pkg.high": "from pkg.low import f\n",
    }
    edges = import_edges(src, "pkg")
    bad = upward_imports(edges, TOY_LAYERS, {}, "pkg")
    assert bad == ["pkg.low (line 2) imports pkg.high: layer 'low' may not import layer 'high'"]
    ring = cycles(edges)
    assert len(ring) == 1
    assert {str(e) for e in ring[0]} == {
        "pkg.high (line 1) imports pkg.low",
        "pkg.low (line 2) imports pkg.high",
    }


def test_checker_resolves_relative_and_from_package_imports():
    src = {
        "pkg": "from pkg import high\n",
        "pkg.low": "",
        "pkg.high": "from . import low\nfrom .low import thing\nimport os\n",
    }
    got = {(e.importer, e.imported) for e in import_edges(src, "pkg") if e.kind != "parent"}
    assert got == {("pkg", "pkg.high"), ("pkg.high", "pkg.low")}
    allowed = {("pkg", "pkg.high"): "the root imports its high module"}
    assert upward_imports(import_edges(src, "pkg"), TOY_LAYERS, allowed, "pkg") == []


def test_checker_finds_a_three_module_ring_and_unlayered_modules():
    src = {"pkg": "", "pkg.a": "import pkg.b\n", "pkg.b": "import pkg.c\n", "pkg.c": "import pkg.a"}
    (ring,) = cycles(import_edges(src, "pkg"))
    assert [e.importer for e in ring] == ["pkg.a", "pkg.b", "pkg.c"]
    with pytest.raises(KeyError, match=r"pkg\.a is in no layer"):
        layer_of("pkg.a", TOY_LAYERS, "pkg")


def test_checker_reads_string_imports():
    """``import_module``, ``__import__`` and ``load_attr`` literals and ``"mod:attr"``
    references are edges; only the module-level calls run at import time."""
    src = {
        "pkg": "",
        "pkg.high": "",
        "pkg.mid": "",
        "pkg.top": "",
        "pkg.low": (
            "import importlib\n"
            "importlib.import_module('pkg.high')\n"
            "def f():\n"
            "    __import__('pkg.mid')\n"
            "    return load_attr('pkg.top:thing', 'x', callable, 'y')\n"
            "ENTRY = 'pkg.high:Cls'\n"
            "NOT_A_REF = 'see pkg.top:thing in the docs'\n"
        ),
    }
    got = {
        (e.imported, e.kind, e.eager)
        for e in import_edges(src, "pkg")
        if e.importer == "pkg.low" and e.kind != "parent"
    }
    assert got == {
        ("pkg.high", "string", True),  # line 2, at import
        ("pkg.mid", "string", False),
        ("pkg.top", "string", False),
        ("pkg.high", "string", False),  # line 6, the entry-point string
    }
    layers = (("low", ("pkg.low",)), ("high", ("pkg.high", "pkg.mid", "pkg.top", "pkg")))
    assert len(upward_imports(import_edges(src, "pkg"), layers, {}, "pkg")) == 4


def test_checker_forbids_same_layer_imports_across_packages_unless_listed():
    src = {"pkg": "", "pkg.a": "", "pkg.a.x": "from pkg.b import y\n", "pkg.b": "y = 1\n"}
    layers = (("one", ("pkg.a", "pkg.b", "pkg")),)
    edges = import_edges(src, "pkg")
    (bad,) = upward_imports(edges, layers, {}, "pkg")
    assert "pkg.a and pkg.b are both in layer 'one'" in bad
    assert upward_imports(edges, layers, {("pkg.a", "pkg.b"): "a reason"}, "pkg") == []


def test_checker_ignores_type_checking_imports_at_import_time():
    src = {
        "pkg": "",
        "pkg.high": "",
        "pkg.low": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import pkg.high\n",
    }
    (e,) = [e for e in import_edges(src, "pkg") if e.imported == "pkg.high"]
    assert not e.eager  # still a dependency for the layer rule, but not run at import
    assert eager_violations(import_edges(src, "pkg"), TOY_LAYERS, {"pkg": ""}, "pkg") == []


def _write_tree(root: Path, files: Mapping[str, str]) -> Path:
    for rel, text in files.items():
        f = root / rel
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_text(textwrap.dedent(text), encoding="utf-8")
    return root


#: A small package shaped like ours: the root registers the envs, passivity is numpy-only.
FAKE_TREE = {
    "fake/__init__.py": """
        try:
            import gymnasium
        except ImportError:
            pass
        else:
            from fake.envs import register
            register()
    """,
    "fake/envs/__init__.py": """
        def register():
            import gymnasium
            gymnasium.register(id="Wall-v0", entry_point="fake.envs.wall:WallEnv")
    """,
    "fake/envs/wall.py": "import mujoco\nfrom fake.loop import tick\n",
    "fake/loop/__init__.py": "",
    "fake/loop/tick.py": "import mujoco\n",
    "fake/passivity/__init__.py": "from fake.passivity.base import PC\n",
    "fake/passivity/base.py": "import numpy\nclass PC: ...\n",
}
FAKE_LAYERS = (
    ("passivity", ("fake.passivity",)),
    ("loop", ("fake.loop",)),
    ("envs", ("fake.envs", "fake")),
)
FAKE_AMBIENT = {"fake": "root", "fake.envs": "registration"}


def test_checker_catches_an_eager_env_import_through_the_root_package(tmp_path):
    """The synthetic violation: the same fake tree is clean, until ``envs/__init__.py``
    imports the env eagerly; then importing ``fake.passivity.base`` would run
    ``fake/__init__`` -> ``fake.envs`` -> ``fake.envs.wall`` (MuJoCo), and the checker names
    that chain, although no module of passivity imports anything upward itself."""
    clean = package_sources(_write_tree(tmp_path / "a", FAKE_TREE) / "fake", "fake")
    edges = import_edges(clean, "fake")
    assert upward_imports(edges, FAKE_LAYERS, {("fake", "fake.envs"): "r"}, "fake") == []
    assert eager_violations(edges, FAKE_LAYERS, FAKE_AMBIENT, "fake") == []

    broken_tree = dict(FAKE_TREE)
    broken_tree["fake/envs/__init__.py"] = "from fake.envs.wall import WallEnv\n" + textwrap.dedent(
        FAKE_TREE["fake/envs/__init__.py"]
    )
    broken = package_sources(_write_tree(tmp_path / "b", broken_tree) / "fake", "fake")
    edges = import_edges(broken, "fake")
    assert upward_imports(edges, FAKE_LAYERS, {("fake", "fake.envs"): "r"}, "fake") == []
    bad = eager_violations(edges, FAKE_LAYERS, FAKE_AMBIENT, "fake")
    chain = [b for b in bad if b.startswith("importing fake.passivity.base (")]
    assert chain == [
        "importing fake.passivity.base (layer 'passivity') runs fake.envs.wall (layer 'envs'): "
        "fake.passivity.base (line 0) runs parent fake.passivity -> "
        "fake.passivity (line 0) runs parent fake -> "
        "fake (line 7) imports fake.envs -> "
        "fake.envs (line 1) imports fake.envs.wall; and fake.loop, fake.loop.tick"
    ]
    # every module below envs is named, the package's __init__ too; envs' own modules are not
    named = {b.split()[1] for b in bad}
    assert named == {"fake.passivity", "fake.passivity.base", "fake.loop", "fake.loop.tick"}


def test_checker_catches_an_eager_env_import_in_the_real_package(sources):
    """The same mutation on our own sources: an eager env import in ``envs/__init__.py``
    would make ``haptic_gym.passivity`` load the loop and MuJoCo; the check fails, naming it."""
    assert eager_violations(import_edges(sources)) == []
    mutated = dict(sources)
    mutated["haptic_gym.envs"] = (
        "from haptic_gym.envs.haptic_wall import HapticWallEnv\n" + sources["haptic_gym.envs"]
    )
    bad = eager_violations(import_edges(mutated))
    (hit,) = [b for b in bad if b.startswith("importing haptic_gym.passivity (layer ")]
    assert "runs haptic_gym.envs.haptic_wall (layer 'envs')" in hit
    assert "haptic_gym (line 12) imports haptic_gym.envs -> " in hit
    assert "haptic_gym.envs (line 1) imports haptic_gym.envs.haptic_wall" in hit
    assert "haptic_gym.device.model" in hit  # the rest it would load: the model, MuJoCo
