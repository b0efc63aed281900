"""The docs a newcomer reads: the README as an index, its quick start, links, table blocks.

The API reference's strict build (``mkdocs build --strict``) is not a test: ``.ci/run`` runs it
after the tests (``./dev.sh docs``).
"""

from __future__ import annotations

import re
import unicodedata
from pathlib import Path

import pytest

from haptic_gym import tables

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = sorted((ROOT / "docs").glob("*.md"))

#: The most lines the README may have (issue 21: an index, not the results).
README_MAX_LINES = 300

LINK = re.compile(r"\]\(([^)\s]+)\)")
BLOCK = re.compile(r"<!-- (/?)table:([\w-]+) -->")


def _slug(heading: str) -> str:
    """GitHub's (and mkdocs' toc) anchor of a Markdown heading."""
    s = unicodedata.normalize("NFKD", heading).lower()
    s = re.sub(r"[^\w\s-]", "", s)
    return re.sub(r"\s", "-", s.strip())


def _anchors(md: Path) -> set[str]:
    text = re.sub(r"```.*?```", "", md.read_text(encoding="utf-8"), flags=re.S)
    return {_slug(h) for h in re.findall(r"^#+ (.+)$", text, flags=re.M)}


def test_readme_is_an_index() -> None:
    lines = README.read_text(encoding="utf-8").splitlines()
    assert len(lines) <= README_MAX_LINES, f"README.md has {len(lines)} lines"
    quick = next(i for i, ln in enumerate(lines) if ln == "## Quick start")
    assert quick < 40, "the quick start must be on the first screen"


def test_readme_quick_start_runs() -> None:
    pytest.importorskip("mujoco")
    text = README.read_text(encoding="utf-8")
    code = re.search(r"## Quick start\n\n```python\n(.*?)```", text, flags=re.S)
    assert code is not None, "README.md has no Python block under '## Quick start'"
    namespace: dict = {}
    exec(compile(code.group(1), "README.md (quick start)", "exec"), namespace)
    assert namespace["m"]["violation_share"] == 0.0
    assert namespace["tau"].shape == (3,)


@pytest.mark.parametrize("md", [README, *DOCS], ids=lambda p: p.relative_to(ROOT).as_posix())
def test_relative_links_resolve(md: Path) -> None:
    text = re.sub(r"```.*?```", "", md.read_text(encoding="utf-8"), flags=re.S)
    bad = []
    for target in LINK.findall(text):
        if re.match(r"[a-z]+:", target):
            continue  # http(s), mailto
        path, _, anchor = target.partition("#")
        dest = (md.parent / path).resolve() if path else md
        if not dest.exists():
            bad.append(f"{target}: no such file")
        elif anchor and dest.suffix == ".md" and anchor not in _anchors(dest):
            bad.append(f"{target}: no heading with that anchor")
    assert not bad, f"{md.name}: " + "; ".join(bad)


def test_table_blocks_are_known_balanced_and_all_placed() -> None:
    seen: set[str] = set()
    for name in tables.FILES:
        text = (ROOT / name).read_text(encoding="utf-8")
        marks = BLOCK.findall(text)
        opened = [n for close, n in marks if not close]
        closed = [n for close, n in marks if close]
        assert opened == closed, f"{name}: unbalanced table markers"
        assert len(set(opened)) == len(opened), f"{name}: a table appears twice"
        unknown = set(opened) - set(tables.TABLES)
        assert not unknown, f"{name}: unknown table blocks {sorted(unknown)}"
        seen |= set(opened)
    assert seen == set(tables.TABLES), f"tables without a block: {set(tables.TABLES) - seen}"
    results = (ROOT / "docs" / "results.md").read_text(encoding="utf-8")
    assert set(tables.TABLES) - {"agents-impulse", "agents-energy"} <= {
        n for close, n in BLOCK.findall(results) if not close
    }, "docs/results.md holds every results table"


def test_a_block_shown_twice_is_the_same_table() -> None:
    texts = {n: (ROOT / n).read_text(encoding="utf-8") for n in tables.FILES}
    for name in tables.TABLES:
        pat = re.compile(rf"<!-- table:{name} -->.*?<!-- /table:{name} -->", re.S)
        found = {f: m.group(0) for f, t in texts.items() if (m := pat.search(t))}
        assert len(set(found.values())) <= 1, f"table {name} differs between {sorted(found)}"


def test_update_tables_rewrites_every_file_with_the_block(tmp_path, monkeypatch) -> None:
    a, b, c = tmp_path / "a.md", tmp_path / "b.md", tmp_path / "c.md"
    a.write_text("x\n<!-- table:t1 -->\nold\n<!-- /table:t1 -->\n<!-- table:t2 -->\n"
                 "old2\n<!-- /table:t2 -->\n")  # fmt: skip
    b.write_text("<!-- table:t1 -->\nold\n<!-- /table:t1 -->\ny\n")
    c.write_text("nothing here\n")
    calls = []

    def make(run: bool) -> str:
        calls.append(run)
        return "new"

    monkeypatch.setattr(tables, "TABLES", {"t1": make, "t2": lambda run: None})
    log = tables.update_tables([a, b, c], run=False)
    assert calls == [False], "a table is made once, however many files show it"
    assert a.read_text().startswith("x\n<!-- table:t1 -->\nnew\n<!-- /table:t1 -->\n")
    assert "old2" in a.read_text(), "a missing source leaves its block as it is"
    assert b.read_text() == "<!-- table:t1 -->\nnew\n<!-- /table:t1 -->\ny\n"
    assert c.read_text() == "nothing here\n"
    assert log[0].startswith("t1: rewritten") and "source missing" in log[1]
    with pytest.raises(ValueError, match="no block for table"):
        tables.update_tables([c], names=["t1"], run=False)
    with pytest.raises(ValueError, match="unknown table"):
        tables.update_tables([a], names=["nope"], run=False)
