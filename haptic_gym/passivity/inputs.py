"""Synthetic, seeded PC input streams: what the controller benchmark and the physics-free
leaderboard episode (:mod:`haptic_gym.leaderboard.testing`) feed a controller."""

from __future__ import annotations

import numpy as np


def controller_inputs(n_ticks: int = 10_000, seed: int = 0, n: int = 3) -> dict[str, np.ndarray]:
    """A fixed, seeded set of PC inputs: feasible references, anisotropic limits and motions.

    ``f_max`` is drawn per tick with one axis down to a third of the others; ``f_ref`` lies inside
    the box; ``v`` is dominated by one axis on half of the ticks; the demand spans 1 % to 10× the
    physical limit, so that limited and unlimited PCs both get tested.
    """
    rng = np.random.default_rng(seed)
    f_max = rng.uniform(5.0, 15.0, (n_ticks, n))
    weak = rng.integers(0, n, n_ticks)
    f_max[np.arange(n_ticks), weak] /= 3.0
    f_ref = rng.uniform(-1.0, 1.0, (n_ticks, n)) * f_max
    v = rng.normal(0.0, 1.0, (n_ticks, n))
    dom = rng.random(n_ticks) < 0.5
    v[dom, 0] *= 6.0
    v *= rng.uniform(0.01, 1.0, (n_ticks, 1))
    ts = 2e-4
    limit = ts * (np.einsum("ij,ij->i", f_ref, v) + np.einsum("ij,ij->i", f_max, np.abs(v)))
    energy = -np.maximum(limit, 1e-9) * np.exp(rng.uniform(np.log(0.01), np.log(10.0), n_ticks))
    # the physical limit of each tick (haptic_gym.passivity.physical_limit, vectorized)
    limit = np.minimum(-energy, np.maximum(0.0, limit))
    return {"f_ref": f_ref, "v": v, "energy": energy, "f_max": f_max, "limit": limit}
