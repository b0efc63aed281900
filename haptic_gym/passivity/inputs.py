"""Synthetic, seeded PC input streams: what the controller benchmark and the physics-free
leaderboard episode (:mod:`haptic_gym.leaderboard.testing`) feed a controller."""

from __future__ import annotations

import numpy as np

#: Armature (rotor) inertia at each joint of the benchmark geometry (kg·m², ``docs/env.md``).
BENCH_ARMATURE = 1.4e-3


def controller_inputs(n_ticks: int = 10_000, seed: int = 0, n: int = 3) -> dict[str, np.ndarray]:
    """A fixed, seeded set of PC inputs: feasible references, anisotropic limits and motions.

    ``f_max`` is drawn per tick with one axis down to a third of the others; ``f_ref`` lies inside
    the box; ``v`` is dominated by one axis on half of the ticks; the demand spans 1 % to 10× the
    physical limit, so that limited and unlimited PCs both get tested.

    Each tick also has a joint-port geometry (its own random stream, so the inputs above do not
    depend on it): a Jacobian ``J = U diag(σ) Vᵀ`` (random rotations, ``σ`` in 0.04–0.10 m,
    condition number <= 2.5, the order of the Delta's), read as ``f_ref = Jᵀ f_wall``; the pull
    direction ``g = J⁻¹ f_wall = (JᵀJ)⁻¹ f_ref``; and the inertia
    ``M = 1.4e-3·I + m_h JᵀJ`` kg·m² (armature plus a handle mass ``m_h`` of 0.3–0.8 kg, the
    device alone to the device with the hand: eigenvalues about 1.9e-3 to 9.4e-3 kg·m²).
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
    geo = np.random.default_rng([seed, 1])
    u, _ = np.linalg.qr(geo.normal(size=(n_ticks, n, n)))
    w, _ = np.linalg.qr(geo.normal(size=(n_ticks, n, n)))
    sigma = geo.uniform(0.04, 0.10, (n_ticks, n))
    jac = np.einsum("kij,kj,klj->kil", u, sigma, w)
    jtj = np.einsum("kji,kjl->kil", jac, jac)
    pull_dir = np.linalg.solve(jtj, f_ref[..., None])[..., 0]
    hand = geo.uniform(0.3, 0.8, n_ticks)
    inertia = BENCH_ARMATURE * np.eye(n) + hand[:, None, None] * jtj
    return {
        "f_ref": f_ref,
        "v": v,
        "energy": energy,
        "f_max": f_max,
        "limit": limit,
        "pull_dir": pull_dir,
        "inertia": inertia,
    }
