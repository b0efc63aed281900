"""Make the shipped stress adversaries: one ``haptic-gym stress`` run per built-in PC with one
budget, and each run's worst operator on that PC's weakest metric shipped as
``agents/stress-<pc>.json`` + ``.pth`` (the safe format), its card scored by
``haptic-gym eval-operator stress-<pc> --write-card``.

    python examples/stress_adversaries.py --out /tmp/stress          # train, ship, score
    python examples/stress_adversaries.py --out /tmp/stress --ship-only

The budget and population are :data:`STRESS_ARGS` (documented in ``docs/agents.md``,
"The shipped stress adversaries"). ``none`` gets no adversary: it renders the wall without a
PC, so there is nothing of its own to break.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
from pathlib import Path

from haptic_gym.passivity import BUILTIN

#: The PCs that get an adversary (every built-in but ``none``).
TARGETS = tuple(pc for pc in BUILTIN if pc != "none")
#: One budget and population for every PC.
STRESS_ARGS = (
    "--budget", "5m", "--motors", "weak-j2", "--emphases", "violations,energy,pulling,chatter",
    "--target-only",
)  # fmt: skip
#: The PCs each shipped card is scored against (every built-in).
SCORED = ",".join(BUILTIN)
ZOO = Path(__file__).resolve().parents[1] / "agents"


def worst_operator(run: Path) -> tuple[str, str, Path]:
    """``(weakest metric, its verdict, the worst operator's card)`` of one stress run."""
    rep = json.loads((run / "stress-report.json").read_text(encoding="utf-8"))
    row = next(r for r in rep["metrics"] if r["weakest"])
    name = row["learned_cell"].split(" ")[0]
    return row["metric"], row["verdict"], run / "agents" / name / f"{name}.json"


def ship(pc: str, run: Path) -> Path:
    """Copy ``run``'s worst operator into the agent zoo as ``stress-<pc>``."""
    metric, verdict, src = worst_operator(run)
    name = f"stress-{pc}"
    card = json.loads(src.read_text(encoding="utf-8"))
    card["description"] = (
        f"{card['description']}; shipped as {pc}'s stress adversary: the worst of a "
        f"haptic-gym stress run ({' '.join(STRESS_ARGS)}) on {pc}'s weakest metric, "
        f"{metric} ({verdict} than the worst scripted cell)"
    )
    card["name"], card["weights"] = name, f"{name}.pth"
    for key in ("scores", "scores_protocol", "scores_environment"):
        card.pop(key, None)
    shutil.copyfile(src.with_suffix(".pth"), ZOO / f"{name}.pth")  # weights_sha256 still holds
    (ZOO / f"{name}.json").write_text(json.dumps(card, indent=2) + "\n", encoding="utf-8")
    return ZOO / f"{name}.json"


def main(argv: list[str] | None = None) -> int:
    """Train (unless ``--ship-only``), ship and score every target's adversary."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", type=Path, required=True, help="folder of the stress runs")
    p.add_argument("--ship-only", action="store_true", help="ship and score finished runs")
    p.add_argument("--targets", default=",".join(TARGETS))
    args = p.parse_args(argv)
    exe = [sys.executable, "-m", "haptic_gym"]
    for pc in args.targets.split(","):
        run = args.out / pc
        if not args.ship_only:
            subprocess.run([*exe, "stress", pc, *STRESS_ARGS, "--out", str(run)], check=True)
        card = ship(pc, run)
        subprocess.run(
            [*exe, "eval-operator", card.stem, "--controllers", SCORED, "--write-card"],
            check=True,
        )
        print(f"shipped {card}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
