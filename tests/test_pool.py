"""The local pool when a worker dies: only the episode that kills it fails."""

from __future__ import annotations

from pathlib import Path

from haptic_gym.harness.pool import iter_local

PLUGINS = Path(__file__).parent / "plugins"


def test_a_worker_that_dies_costs_only_the_episode_that_killed_it(monkeypatch):
    monkeypatch.syspath_prepend(str(PLUGINS))
    monkeypatch.setenv("PYTHONPATH", str(PLUGINS))  # the spawned workers import it too
    eps = [
        {"suite": "t", "controller": c, "scenario": "s", "device": "equal", "seed": k,
         "duration": 1.0}
        for c in ("good", "bad", "good2")
        for k in range(4)
    ]  # fmt: skip
    recs = {(r["controller"], r["seed"]): r for r in iter_local(eps, "crashing_episode:episode", 2)}
    assert len(recs) == 12
    failed = sorted(k for k, r in recs.items() if r.get("error"))
    assert failed == [("bad", 0), ("bad", 2)]
    assert all("worker process died" in recs[k]["error"] for k in failed)
    for (c, k), r in recs.items():
        if (c, k) not in failed:
            assert r["metrics"] == {"x": k + (10.0 if c == "good2" else 0.0)}
