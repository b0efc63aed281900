"""The package's imports point down the layers, with no cycle between modules.

Every module of ``haptic_gym`` is parsed (``ast``, nothing is executed) and every import of a
``haptic_gym`` module is an edge, wherever it stands: at the top, inside a function (a lazy
import still makes a dependency) or under ``if TYPE_CHECKING``. The layers are
:data:`LAYERS`, the table in ``docs/architecture.md``; a module may import from its own layer
or a lower one, and no set of modules may import each other in a ring.
"""

from __future__ import annotations

import ast
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import pytest

PACKAGE = "haptic_gym"
ROOT = Path(__file__).resolve().parents[1] / PACKAGE

#: The layers, lowest first: ``(name, modules)``. A module belongs to the entry that names it or
#: its closest enclosing package (``haptic_gym.cli.leaderboard`` is in ``cli``, the rest of
#: ``haptic_gym.leaderboard`` in ``leaderboard``). The root package ``haptic_gym`` (which
#: registers the env) is matched by its exact name only.
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    # leaf utilities: import nothing of the package
    ("utilities", ("haptic_gym.validation", "haptic_gym.plots", "haptic_gym.provenance")),
    ("passivity", ("haptic_gym.passivity",)),
    ("device/world", ("haptic_gym.device", "haptic_gym.world")),
    ("loop", ("haptic_gym.loop",)),
    # pure functions of a trace: read the trace schema's tolerances
    ("metrics", ("haptic_gym.metrics",)),
    ("envs", ("haptic_gym.envs", "haptic_gym")),
    ("wrappers", ("haptic_gym.wrappers", "haptic_gym.video")),
    ("operators", ("haptic_gym.operators",)),
    ("scenarios", ("haptic_gym.scenarios",)),
    # the paper's experiments: runs and measures over the paper's scenarios
    ("experiments", ("haptic_gym.experiments",)),
    # studies over scenarios: the leaderboard, the physics-convergence study and the analytic
    # checks of the simulator on the 1-DoF slider, the Z-width maps
    (
        "leaderboard",
        (
            "haptic_gym.leaderboard",
            "haptic_gym.studies.convergence",
            "haptic_gym.studies.analytic",
            "haptic_gym.studies.zwidth",
        ),
    ),
    (
        "cli",
        (
            "haptic_gym.cli",
            "haptic_gym.__main__",
            "haptic_gym.bench",
            "haptic_gym.tables",
            "haptic_gym.cli.operators",
            "haptic_gym.cli.leaderboard",
            "haptic_gym.cli.zwidth",
        ),
    ),
)

#: Import edges that close a known cycle, ``(importer, imported)``, each with the fix that
#: removes it; nothing may be added here. (Empty: the loop package's ring ended when
#: ``RunStats`` moved to ``loop/stats.py``.)
KNOWN_CYCLE_EDGES: frozenset[tuple[str, str]] = frozenset()


@dataclass(frozen=True)
class Edge:
    """One import: ``importer`` (its line ``line``) imports module ``imported``."""

    importer: str
    imported: str
    line: int

    def __str__(self) -> str:
        return f"{self.importer} (line {self.line}) imports {self.imported}"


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


def import_edges(sources: Mapping[str, str], package: str = PACKAGE) -> list[Edge]:
    """Every import of a module of ``package`` by a module of ``sources``, at any depth.

    ``from p import name`` is an edge to ``p.name`` when that is a module, else to ``p``.
    Relative imports are resolved against the importer's package.
    """
    edges = []
    for mod, src in sources.items():
        is_pkg = mod == package or any(m.startswith(mod + ".") for m in sources)
        here = mod if is_pkg else mod.rpartition(".")[0]
        for node in ast.walk(ast.parse(src, filename=mod)):
            targets: list[str] = []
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
            for t in targets:
                if t != package and not t.startswith(package + "."):
                    continue
                target = _resolve(t, sources)
                if target is not None and target != mod:
                    edges.append(Edge(mod, target, node.lineno))
    return list(dict.fromkeys(edges))  # one edge per statement and target


def layer_of(module: str, layers=LAYERS, package: str = PACKAGE) -> int:
    """Index in ``layers`` of the entry that names ``module`` or its closest package.

    Raises:
        KeyError: for a module no entry covers (it must be added to the table).
    """
    best, best_len = None, -1
    for i, (_name, mods) in enumerate(layers):
        for m in mods:
            hit = module == m or (m != package and module.startswith(m + "."))
            if hit and len(m) > best_len:
                best, best_len = i, len(m)
    if best is None:
        raise KeyError(f"{module} is in no layer: add it to LAYERS (and docs/architecture.md)")
    return best


def upward_imports(edges: Iterable[Edge], layers=LAYERS) -> list[str]:
    """One line per import from a lower layer to a higher one."""
    bad = []
    for e in edges:
        lo, hi = layer_of(e.importer, layers), layer_of(e.imported, layers)
        if hi > lo:
            bad.append(f"{e}: layer {layers[lo][0]!r} may not import layer {layers[hi][0]!r}")
    return bad


def cycles(edges: Iterable[Edge]) -> list[list[Edge]]:
    """One import ring per strongly connected set of modules (Tarjan), as its edges."""
    graph: dict[str, dict[str, Edge]] = {}
    for e in edges:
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
def edges() -> list[Edge]:
    return import_edges(package_sources())


def test_every_module_is_in_a_layer(edges):
    missing = []
    for mod in package_sources():
        try:
            layer_of(mod)
        except KeyError as exc:
            missing.append(exc.args[0])
    assert not missing, "\n".join(missing)


def test_imports_point_down_the_layers(edges):
    bad = upward_imports(edges)
    assert not bad, "imports from a lower layer to a higher one:\n" + "\n".join(bad)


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


# ------------------------------------------------------------------------ the checker
TOY_LAYERS = (("low", ("pkg.low",)), ("high", ("pkg.high", "pkg")))


def test_checker_names_a_lazy_upward_import():
    src = {
        "pkg": "",
        "pkg.low": "def f():\n    from pkg.high import g\n    return g\n",
        "pkg.high": "from pkg.low import f\n",
    }
    edges = import_edges(src, "pkg")
    bad = upward_imports(edges, TOY_LAYERS)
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
    got = {(e.importer, e.imported) for e in import_edges(src, "pkg")}
    assert got == {("pkg", "pkg.high"), ("pkg.high", "pkg.low")}
    assert upward_imports(import_edges(src, "pkg"), TOY_LAYERS) == []


def test_checker_finds_a_three_module_ring_and_unlayered_modules():
    src = {"pkg": "", "pkg.a": "import pkg.b\n", "pkg.b": "import pkg.c\n", "pkg.c": "import pkg.a"}
    (ring,) = cycles(import_edges(src, "pkg"))
    assert [e.importer for e in ring] == ["pkg.a", "pkg.b", "pkg.c"]
    with pytest.raises(KeyError, match=r"pkg\.a is in no layer"):
        layer_of("pkg.a", TOY_LAYERS, "pkg")
