"""The README's tables, regenerated from the runs that make them (never copied by hand).

Each table lives in ``README.md`` between two markers::

    <!-- table:NAME -->
    ...
    <!-- /table:NAME -->

and :func:`update_readme` replaces what is between them with the table made from its source:

=========================  ====================================================================
name                       source
=========================  ====================================================================
``convergence-ideal``      ``haptic-gym bench convergence --sensing ideal --out DIR`` (summary)
``convergence-realistic``  the same with ``--sensing realistic``
``leaderboard-ideal``      ``haptic-gym leaderboard --sensing ideal --out DIR`` (its table)
``leaderboard-realistic``  the same with ``--sensing realistic``
``ranking-sensing``        both leaderboards' rankings side by side
``bench-env``              ``haptic-gym bench env`` (run when the table is made)
``agents-violations``      the shipped agents' cards (``scores``: ``haptic-gym eval-operator
                           NAME --controllers ... --write-card``), share of ticks over a limit
``agents-impulse``         the same cards, violation impulse (N·m·s)
``agents-energy``          the same cards, most negative true port energy (mJ)
``agents-pulling``         the same cards, share of contact ticks pulling into the wall
=========================  ====================================================================

The agent tables read only the cards (no run): a row per shipped agent, a column per PC its
card was scored against, the PC it was trained against in bold. ``--readme docs/agents.md``
rewrites the same blocks there.

``haptic-gym tables`` (``./dev.sh tables``) runs what is missing, reusing stored results (the
leaderboard resumes; a convergence study is rerun only with ``--rerun``), then rewrites the
blocks. A table whose source is missing and was not asked to run is left as it is, with a line
on the console.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from pathlib import Path

__all__ = ["TABLES", "replace_block", "update_readme"]

#: Where the sources are kept (git-ignored), relative to the working directory.
OUT = Path("haptic_gym_out")


def replace_block(text: str, name: str, content: str) -> str:
    """``text`` with the block ``name`` replaced by ``content``.

    Raises:
        ValueError: When the markers of ``name`` are missing or unbalanced.
    """
    start, end = f"<!-- table:{name} -->", f"<!-- /table:{name} -->"
    pat = re.compile(re.escape(start) + r".*?" + re.escape(end), re.S)
    if len(pat.findall(text)) != 1:
        raise ValueError(f"README has no single '{start}' ... '{end}' block")
    return pat.sub(lambda _m: f"{start}\n{content.strip()}\n{end}", text)


def _convergence(sensing: str) -> Callable[[bool], str | None]:
    def make(run: bool) -> str | None:
        path = OUT / f"convergence-{sensing}" / "convergence.json"
        if run and not path.exists():
            from haptic_gym.cli import main

            out = str(path.parent)
            main(["bench", "convergence", "--sensing", sensing, "--summary", "--out", out])
        if not path.exists():
            return None
        from haptic_gym.convergence import convergence_markdown

        return convergence_markdown(json.loads(path.read_text()), cells_table=False)

    return make


def _leaderboard_dir(sensing: str) -> Path:
    # ideal is the main job's folder (./dev.sh main), so the two share their results
    return OUT / ("leaderboard" if sensing == "ideal" else f"leaderboard-{sensing}")


def _leaderboard_json(sensing: str, run: bool) -> dict | None:
    out = _leaderboard_dir(sensing)
    if run:
        from haptic_gym.cli import main

        main(["leaderboard", "--sensing", sensing, "--out", str(out)])
    path = out / "leaderboard.json"
    return json.loads(path.read_text()) if path.exists() else None


def _leaderboard(sensing: str) -> Callable[[bool], str | None]:
    def make(run: bool) -> str | None:
        if _leaderboard_json(sensing, run) is None:
            return None
        md = (_leaderboard_dir(sensing) / "leaderboard.md").read_text(encoding="utf-8")
        lines = md.splitlines()
        start = next(i for i, ln in enumerate(lines) if ln.startswith("| rank"))
        end = start
        while end < len(lines) and lines[end].startswith("|"):
            end += 1
        caption = next((ln for ln in lines[end:] if ln.startswith("Ranking")), "")
        head = next((ln for ln in lines if ln.startswith("Suite `")), "")
        return "\n".join([head, "", *lines[start:end], "", caption])

    return make


def _ranking_sensing(run: bool) -> str | None:
    """Both leaderboards' ranks side by side, with the numbers that moved them."""
    boards = {s: _leaderboard_json(s, False) for s in ("ideal", "realistic")}
    if any(b is None for b in boards.values()):
        return None
    rows = {}
    for s, b in boards.items():
        for r in b["ranking"]:
            m = r["metrics"]
            rows.setdefault(r["controller"], {})[s] = (
                r["rank"],
                m["energy_true_min"]["mean"] * 1e3,
                m["violation_share"]["mean"] * 100,
                m["force_rms_error"]["mean"],
                m["inversion_share"]["mean"] * 100,
            )
    order = sorted(rows, key=lambda c: rows[c].get("ideal", (99,))[0])
    out = [
        "| controller | rank ideal | rank realistic | E_true min (mJ) ideal / realistic "
        "| violations (% ticks) | force RMS error (N) | pulling (% contact) |",
        "|:---|---:|---:|---:|---:|---:|---:|",
    ]
    for c in order:
        i, r = rows[c].get("ideal"), rows[c].get("realistic")
        if i is None or r is None:
            continue
        out.append(
            f"| `{c}` | {i[0]} | {r[0]} | {i[1]:.2f} / {r[1]:.2f} | {i[2]:.1f} / {r[2]:.1f} "
            f"| {i[3]:.2f} / {r[3]:.2f} | {i[4]:.1f} / {r[4]:.1f} |"
        )
    return "\n".join(out)


def _bench_env(run: bool) -> str | None:
    if not run:
        return None
    from haptic_gym.envs.bench import bench_env

    return bench_env()


#: The shipped agents' rows in this order (any other agent follows, sorted).
AGENT_ORDER = (
    "adversary-norm-limited",
    "adversary-prioritized",
    "stressor-prioritized",
    "stressor-prioritized-box-sampled",
    "stressor-prioritized-active-set",
    "anisotropic-explorer",
)


def _agents(metric: str, fmt: Callable[[float], str]) -> Callable[[bool], str | None]:
    """A cross-evaluation table of ``metric`` from the shipped agents' card scores."""

    def make(run: bool) -> str | None:
        from haptic_gym.operators.trained import list_agents, shipped_card

        names = list_agents()
        names = [n for n in AGENT_ORDER if n in names] + sorted(set(names) - set(AGENT_ORDER))
        cards = [shipped_card(n) for n in names]
        pcs: list[str] = []
        for c in cards:
            pcs += [pc for pc in c["scores"] if pc not in pcs]
        out = [
            "| operator (trained against) | " + " | ".join(f"`{pc}`" for pc in pcs) + " |",
            "|---|" + "---:|" * len(pcs),
        ]
        for c in cards:
            target = c["env"]["controller"]
            cells = []
            for pc in pcs:
                s = c["scores"].get(pc)
                v = "–" if s is None else fmt(s[metric])
                cells.append(f"**{v}**" if pc == target else v)
            out.append(f"| `{c['name']}` ({target}) | " + " | ".join(cells) + " |")
        return "\n".join(out)

    return make


#: Table name -> function(run: bool) -> Markdown or None (source missing).
TABLES: dict[str, Callable[[bool], str | None]] = {
    "convergence-ideal": _convergence("ideal"),
    "convergence-realistic": _convergence("realistic"),
    "leaderboard-ideal": _leaderboard("ideal"),
    "leaderboard-realistic": _leaderboard("realistic"),
    "ranking-sensing": _ranking_sensing,
    "bench-env": _bench_env,
    "agents-violations": _agents("violation_share", lambda v: f"{v:.3f}"),
    "agents-impulse": _agents("violation_impulse", lambda v: f"{v:.3g}"),
    "agents-energy": _agents("energy_true_min", lambda v: f"{v * 1e3:.2f}"),
    "agents-pulling": _agents("inversion_share", lambda v: f"{v:.3f}"),
}


def update_readme(
    readme: str | Path = "README.md", names: list[str] | None = None, run: bool = True
) -> list[str]:
    """Rewrite the README's table blocks from their sources.

    Args:
        readme: The README file.
        names: Tables to rewrite (default: every block the README has).
        run: Run a missing source (else leave its block as it is).

    Returns:
        One line per table: what was done.
    """
    path = Path(readme)
    text = path.read_text(encoding="utf-8")
    present = re.findall(r"<!-- table:([\w-]+) -->", text)
    todo = names or [n for n in present if n in TABLES]
    unknown = [n for n in todo if n not in TABLES]
    if unknown:
        raise ValueError(f"unknown table(s) {', '.join(unknown)}; known: {', '.join(TABLES)}")
    log = []
    for name in todo:
        content = TABLES[name](run)
        if content is None:
            log.append(f"{name}: source missing, left as it is")
            continue
        text = replace_block(text, name, content)
        log.append(f"{name}: rewritten")
    path.write_text(text, encoding="utf-8")
    return log
