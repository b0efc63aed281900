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
``chatter``                both leaderboards' chatter share per cell, actuator-aware PCs
``paper-claims``           the paper's claims, run when the table is made (seed 0)
``bench-controllers``      ``haptic-gym bench controllers`` (run when the table is made)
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


def _haptic_gym(*args: str) -> None:
    """Run ``haptic-gym ARGS`` as a user would (its own process, its output on the console).

    Raises:
        RuntimeError: When it fails.
    """
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-m", "haptic_gym", *args], check=False)
    if done.returncode != 0:
        raise RuntimeError(f"haptic-gym {' '.join(args)} failed (exit {done.returncode})")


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
            _haptic_gym(
                "bench", "convergence", "--sensing", sensing, "--summary", "--out", str(path.parent)
            )
        if not path.exists():
            return None
        from haptic_gym.convergence import convergence_markdown

        # a study of further controllers (e.g. --controllers qp,... --out DIR-more) joins it
        study = json.loads(path.read_text())
        for more in sorted(OUT.glob(f"convergence-{sensing}-*/convergence.json")):
            extra = json.loads(more.read_text())
            if extra["settings"] == study["settings"] and extra["reference"] == study["reference"]:
                study["rows"] += extra["rows"]
        return convergence_markdown(study, cells_table=False)

    return make


def _leaderboard_dir(sensing: str) -> Path:
    # ideal is the main job's folder (./dev.sh main), so the two share their results
    return OUT / ("leaderboard" if sensing == "ideal" else f"leaderboard-{sensing}")


def _leaderboard_json(sensing: str, run: bool) -> dict | None:
    out = _leaderboard_dir(sensing)
    if run:
        _haptic_gym("leaderboard", "--sensing", sensing, "--out", str(out))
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


def _claim_episode(pc: str, scenario: str, observer: str, port: str = "joint") -> dict:
    import numpy as np

    from haptic_gym.metrics import summarize
    from haptic_gym.scenarios import run_scenario

    trace, _info = run_scenario(pc, scenario, 0, observer=observer, port=port)
    m = summarize(trace)
    d = trace["tau_cmd"] - trace["tau_ref"]
    m["norm_ratio"] = float(
        np.max(np.linalg.norm(d, axis=1) / np.linalg.norm(trace["tau_max"], axis=1))
    )
    return m


def _paper_claims(run: bool) -> str | None:
    """The paper's claims against this simulation (seed 0, the scenarios of
    ``tests/test_paper_claims.py``), under the paper's power observer and the exact one."""
    if not run:
        return None
    ep = _claim_episode
    pct = "{:.1%}".format
    rows = []
    nl = {(sc, o): ep("norm-limited", sc, o) for sc in ("slide-anisotropic", "weak-joint")
          for o in ("power", "displacement")}  # fmt: skip
    for sc, label in (
        ("slide-anisotropic", "Exp. 1, slide"),
        ("weak-joint", "Exp. 2, joint 2 at a third"),
    ):
        p, d = nl[(sc, "power")], nl[(sc, "displacement")]
        holds_p = p["violation_share"] > 0 and p["norm_ratio"] <= 1 + 1e-9
        rows.append((
            f"norm-limited exceeds a joint's limit while its norm bound holds ({label})",
            f"{pct(p['violation_share'])} of ticks, peak {p['violation_peak']:.2f}× over",
            f"{pct(d['violation_share'])} of ticks, peak {d['violation_peak']:.2f}× over",
            "holds" if holds_p else "**disagrees** with the paper's observer (holds with the exact one)",
        ))  # fmt: skip
    scen = ("approach-hold", "slide-anisotropic", "weak-joint", "contact-compare")
    pr_p = max(ep("prioritized", sc, "power")["violation_share"] for sc in scen)
    pr_d = [ep("prioritized", sc, "displacement") for sc in scen]
    box = max(ep("prioritized-box", sc, o)["violation_share"] for sc in scen
              for o in ("power", "displacement"))  # fmt: skip
    rows.append((
        "prioritized keeps every joint within its own limit (4 scenarios)",
        f"`prioritized` {pct(pr_p)} of ticks at most",
        f"`prioritized` {pct(min(m['violation_share'] for m in pr_d))}–"
        f"{pct(max(m['violation_share'] for m in pr_d))}, all amplifying; `prioritized-box` {pct(box)}",
        "holds (the published bound only with the paper's observer)",
    ))  # fmt: skip
    inv = {(pc, o, port): ep(pc, "approach-hold", o, port)["inversion_share"]
           for pc in ("reference-direction", "prioritized", "prioritized-box", "prioritized-active-set")
           for o in ("power", "displacement") for port in ("cartesian", "joint")}  # fmt: skip
    rows.append((
        "reference-direction pulls the operator into the wall, prioritized never (approach-hold)",
        f"nothing pulls (reference-direction {pct(inv[('reference-direction', 'power', 'cartesian')])})",
        f"Cartesian port: reference-direction {pct(inv[('reference-direction', 'displacement', 'cartesian')])}, "
        f"prioritized {pct(inv[('prioritized', 'displacement', 'cartesian')])}; joint port: prioritized "
        f"{pct(inv[('prioritized', 'displacement', 'joint')])}, prioritized-box "
        f"{pct(inv[('prioritized-box', 'displacement', 'joint')])}, prioritized-active-set "
        f"{pct(inv[('prioritized-active-set', 'displacement', 'joint')])}",
        "holds with the exact observer in the Cartesian port; in the joint port only "
        "`prioritized-active-set` never pulls",
    ))  # fmt: skip
    e3 = {(pc, o): ep(pc, "contact-compare", o) for pc in ("norm-limited", "prioritized")
          for o in ("power", "displacement")}  # fmt: skip
    a, b = e3[("norm-limited", "power")], e3[("prioritized", "power")]
    c, d = e3[("norm-limited", "displacement")], e3[("prioritized", "displacement")]
    rows.append((
        "Exp. 3: norm-limited ~17 N oscillating with sign inversions, prioritized ~25 N nearly "
        "constant, prioritized's damping higher",
        f"{a['contact_force_mean']:.1f} vs {b['contact_force_mean']:.1f} N, oscillation "
        f"{a['oscillation']:.1f} vs {b['oscillation']:.1f} N, pulling {pct(a['inversion_share'])} vs "
        f"{pct(b['inversion_share'])}, damping {a['damping_mean']:.1f} vs {b['damping_mean']:.1f}",
        f"{c['contact_force_mean']:.1f} vs {d['contact_force_mean']:.1f} N, oscillation "
        f"{c['oscillation']:.1f} vs {d['oscillation']:.1f} N, pulling {pct(c['inversion_share'])} vs "
        f"{pct(d['inversion_share'])}",
        "**disagrees** on the forces (our hold pins the mean force at the hand's set-point: issue 11); "
        "holds on sign inversions and damping",
    ))  # fmt: skip
    out = [
        "| claim (paper) | ours, paper's power observer (norm-limited vs prioritized) "
        "| ours, exact displacement observer | verdict |",
        "|---|---|---|---|",
    ]
    out += [f"| {r[0]} | {r[1]} | {r[2]} | {r[3]} |" for r in rows]
    return "\n".join(out)


#: The PCs that bound their command by the actuators (issue 13 compares chatter among them).
ACTUATOR_AWARE = (
    "prioritized-active-set",
    "prioritized-box-sampled",
    "prioritized-box",
    "prioritized",
    "norm-limited",
    "qp",
)


def _chatter(run: bool) -> str | None:
    """Chatter share per suite cell of the actuator-aware PCs, both sensing presets."""
    boards = {s: _leaderboard_json(s, False) for s in ("ideal", "realistic")}
    if any(b is None for b in boards.values()):
        return None
    out = [
        "| sensing | cell | " + " | ".join(f"`{c}`" for c in ACTUATOR_AWARE) + " |",
        "|---|---|" + "---:|" * len(ACTUATOR_AWARE),
    ]
    lowest = dict.fromkeys(boards, 0)
    n_cells = dict.fromkeys(boards, 0)
    for sensing, b in boards.items():
        cells = b["cells"]
        if any("chatter_share" not in next(iter(cells[c].values())) for c in ACTUATOR_AWARE):
            return None  # a board from before the chatter metric
        for cell in cells[ACTUATOR_AWARE[0]]:
            vals = [cells[c][cell]["chatter_share"]["mean"] for c in ACTUATOR_AWARE]
            best = min(vals)
            n_cells[sensing] += 1
            lowest[sensing] += vals[0] <= best + 1e-12
            marks = [f"**{v:.1%}**" if v <= best + 1e-12 else f"{v:.1%}" for v in vals]
            out.append(f"| {sensing} | `{cell}` | " + " | ".join(marks) + " |")
    tally = "; ".join(f"{s}: lowest in {lowest[s]} of {n_cells[s]} cells" for s in boards)
    return "\n".join([*out, "", f"`prioritized-active-set` {tally} (bold: the lowest of the row)."])


def _bench_controllers(run: bool) -> str | None:
    if not run:
        return None
    from haptic_gym.bench import bench_controllers

    return bench_controllers()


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
    "chatter": _chatter,
    "paper-claims": _paper_claims,
    "bench-controllers": _bench_controllers,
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
