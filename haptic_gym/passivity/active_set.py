"""``prioritized-active-set``: box-exact, no pull in the port's geometry, inertia-aware damping.

The derivation is in :class:`PrioritizedActiveSet`'s docstring and in ``docs/controllers.md``.
"""

from __future__ import annotations

import math

import numpy as np

from haptic_gym.passivity.base import DIRECTION_EPS, VV_REST, PassivityController
from haptic_gym.passivity.controllers import sampled_damper_cap
from haptic_gym.passivity.kernels import FREE_PULL_EPS

_INF = math.inf


#: Default ``horizon`` of :class:`PrioritizedActiveSet` (s): the observer's reservoir drains over
#: about 10 ticks at 5 kHz instead of in one (the torque jump of a PC that waits for ``E < 0``).
DEFAULT_HORIZON = 2e-3


def damper_room(q: float, p: float, r: float, s: float, uu: float, ts: float) -> float:
    """Largest ``α >= 0`` keeping ``Ts·dᵀM⁻¹d <= -v·d`` after ``d ← d - α u``.

    With ``q = dᵀM⁻¹d``, ``p = -v·d`` (>= 0), ``r = dᵀM⁻¹u``, ``s = uᵀM⁻¹u`` and
    ``uu = v·u = uᵀu``, the condition is ``Ts s α² - 2 (Ts r + uu/2) α + (Ts q - p) <= 0``; its
    larger root, written without cancellation. ``h = Ts q - p <= 0`` holds before the move.
    """
    b = ts * r + 0.5 * uu
    h = ts * q - p
    if h > 0.0:  # rounding of a bound met exactly: no room
        h = 0.0
    root = math.sqrt(b * b - ts * s * h)
    if b >= 0.0:
        return (b + root) / (ts * s)
    return -h / (root - b) if root - b > 0.0 else 0.0


class PrioritizedActiveSet(PassivityController):
    """Prioritized dissipation that walks the actuator box's active set (ours).

    One tick: reference ``f`` (port coordinates), velocity ``v``, demand ``D = -E > 0``, limits
    ``m``, the pull direction ``g`` (:meth:`set_geometry`; ``g = f`` when not set) and the port
    inertia ``M`` (:meth:`set_geometry`; ``mass·I`` when not set). The command ``c = f + d``
    dissipates ``Ts·(-d·v)`` and keeps, exactly in exact arithmetic:

    * the box ``|c_i| <= m_i`` (given a feasible reference ``|f_i| <= m_i``);
    * no pull: ``g·c >= min(0, g·f)`` (so ``g·c >= 0`` whenever ``g·f >= 0``, and a reference
      that already pulls is never made to pull more);
    * the no-reversal damper bound on the whole damping force, ``Ts·dᵀM⁻¹d <= -d·v``. With
      ``v' = v + Ts M⁻¹d`` the velocity ``d``, held for one tick on the inertia alone, leaves,
      it reads ``d·v' <= 0``: at the end of the tick the damping still opposes the motion (it
      has slowed it, not reversed it), and the kinetic energy falls monotonically over the
      tick. For a damper along one direction ``u``, ``d = -α u``, it is ``α <= m_u/Ts`` with
      ``m_u = uᵀu / uᵀM⁻¹u`` the inertia the damper feels along ``u`` (for a non-diagonal
      ``M`` this is at most ``uᵀMu/uᵀu``, and at least the smallest eigenvalue of ``M``): half
      of Colgate & Schenkel's sampled-damper bound ``2 m_u/Ts``, which only keeps the kinetic
      energy from growing and at which the damped velocity flips sign every tick (the chatter
      a PC at its cap shows). Each stage's damping obeys its own bound as well
      (``α_k <= m_k/Ts``).

    Derivation. *Stage 1* (along ``f``, the paper's priority), ``p = f·v/fᵀf``:
    ``d = -α p f``, ``c = (1 - α p) f``, dissipating ``Ts α p² fᵀf``. For ``p > 0`` the
    command shrinks: ``α <= 1/p`` keeps ``c = s f`` with ``s >= 0``, hence in the box and with
    ``g·c = s g·f`` of the sign of ``g·f``. For ``p < 0`` it grows by ``1 + α|p|``: the ratio
    test ``α <= min_i (m_i/|f_i| - 1)/|p|`` keeps the box, and ``α = 0`` if ``g·f < 0`` (it
    would pull more). The damper bound reads ``α <= fᵀf / (Ts fᵀM⁻¹f)``.

    *Stage 2* (the residual), a walk over the box's active set. With ``S`` the axes already at
    a bound and ``F`` the free ones, ``u`` is the orthogonal projection of ``v`` onto
    ``W = {x : x_S = 0, g·x = 0}``: ``u = v_F - (g_F·v_F / g_Fᵀg_F) g_F``. Moving ``c ← c - α u``
    changes no saturated axis, leaves ``g·c`` as stage 1 left it (``g·u = 0``) and dissipates
    ``Ts α v·u = Ts α uᵀu`` (``u`` is a projection of ``v``). ``α`` is the smallest of: the
    residual demand ``D/(Ts uᵀu)``; the box ratio test on the free axes,
    ``(m_i + sign(u_i) c_i)/|u_i|``; this direction's damper bound ``uᵀu/(Ts uᵀM⁻¹u)``; and
    the room left in the whole-force bound, the larger root of
    ``Ts s α² - 2 (Ts r + uᵀu/2) α + (Ts q - P) <= 0`` (``q = dᵀM⁻¹d``, ``P = -v·d``,
    ``r = dᵀM⁻¹u``, ``s = uᵀM⁻¹u``; :func:`damper_room`). If the box test bound, that axis
    joins ``S`` and the walk goes on along the new projection. For ``g = f`` its first step is
    ``prioritized-box``'s second stage; the next ones keep dissipating on the axes that still
    have room, where ``prioritized-box`` stops at the first limit.

    *Stage 3* (what demand is left once stage 2 stops): the no-pull slack. The walk drops
    ``g·x = 0`` from ``W`` (``u = v_F``) and goes on with the same bounds plus
    ``α <= (g·c - min(0, g·f)) / g·u`` when ``g·u > 0``; when that one binds, ``g·c`` has reached
    its floor and the walk takes ``g·x = 0`` back for the rest. So the force along ``g`` (the
    wall's normal) is given up only for demand nothing else can pay, and never below zero.

    Each step saturates one more axis or switches the ``g`` constraint (off once, on once), so
    there are at most ``n + 3`` steps: a closed form (the breakpoints of a piecewise-linear
    path), not an iteration to a tolerance. What ``qp`` can still reach and this cannot: the
    optimum of a linear program over the box may need an order of moves the greedy walk does
    not take, and the demand beyond the damper bound, which ``qp`` does not have.

    Why the whole-force bound: the stages' directions are orthogonal in port coordinates but
    coupled through ``M``, and successive walk directions can be nearly parallel, so per-stage
    caps alone can add up to a damping well above ``m/Ts`` along one direction.

    *The demand* (what :meth:`step` hands the walk; :meth:`dissipate` takes ``D = -E`` as
    given). A PC that waits for ``E < 0`` pays a reservoir that runs dry during a fast outward
    motion all at once: the whole force drops to zero in one tick and comes back the next,
    the torque jump every TDPA PC shows. With a ``horizon`` ``H`` (s), ``N = H/Ts`` ticks,
    ``step`` asks instead for the demand that keeps the next tick's energy, predicted with
    this tick's reference, at or above ``(1 - 1/N)·E`` when ``E > 0`` and at zero when
    ``E <= 0``: ``D = Ts·max(0, f·v) - E/N`` for ``E > 0``, ``D = Ts·max(0, f·v) - E`` for
    ``E <= 0`` (acting only when ``D > 0``). The reservoir then drains at most geometrically,
    over about ``N`` ticks, and the force fades with it. The demand is never below the plain
    one (``-E`` when ``E < 0``): the extra is dissipated early, never owed. Only the predicted
    outflow counts (``max(0, ·)``): a motion into the wall is not counted on to pay.

    ``alpha`` is stage 1's damping, ``alpha_o`` that of the walk's first step that moves (the
    paper's ``α_o``).

    Args:
        mass: Fallback inertia ``mass·I`` when no inertia is set (port units: kg·m² in the
            joint port, kg in the Cartesian port); default 2e-3 kg·m², below the device's
            3.3e-3 kg·m² joint inertia, so the fallback cap is on the safe side there.
        ts: Sample time (s).
        observer: Observer form.
        horizon: ``H`` (s), at least ``ts``: the reservoir drains over about ``H/ts`` ticks;
            default 2e-3 s (10 ticks at 5 kHz). ``None``: the plain demand ``D = -E``, acting
            only when ``E < 0``, as the other PCs.

    Raises:
        ValueError: for a ``horizon`` that is not a finite number of seconds >= ``ts``.
    """

    name = "prioritized-active-set"
    kernel = "prioritized-active-set"
    summary = (
        "ours: prioritized along f_ref, then an exact active-set walk on the box; no pull "
        "along the port's g; no-reversal damper bound from the inertia; the reservoir drains "
        "over a horizon, not in one tick"
    )
    uses_geometry = True

    def __init__(
        self,
        mass: float = 2e-3,
        ts: float = 2e-4,
        observer: str = "displacement",
        horizon: float | None = DEFAULT_HORIZON,
    ):
        super().__init__(ts=ts, observer=observer)
        self.mass, _ = sampled_damper_cap(mass, self.ts)
        if horizon is not None:
            if (
                isinstance(horizon, (bool, np.bool_))
                or not isinstance(horizon, (int, float))
                or not math.isfinite(horizon)
                or horizon < self.ts
            ):
                raise ValueError(
                    f"horizon must be a finite number of seconds >= ts = {self.ts:g} s, or "
                    f"None, got {horizon!r}"
                )
            self._drain = self.ts / float(horizon)
        self.horizon = None if horizon is None else float(horizon)
        self._geometry_changed(True)

    # ------------------------------------------------------------------ geometry
    def _geometry_changed(self, inertia_changed: bool) -> None:
        g = self._pull
        self._g3 = g is not None and g.shape[0] == 3
        if self._g3:
            self._gx, self._gy, self._gz = g.tolist()  # type: ignore[union-attr]
        if not inertia_changed:
            return
        inertia = self._inertia
        if inertia is None or isinstance(inertia, float):
            w = 1.0 / (self.mass if inertia is None else inertia)
            self._minv: np.ndarray | float = w
            self._w3 = True
            self._w00 = self._w11 = self._w22 = w
            self._w01 = self._w02 = self._w12 = 0.0
            return
        n = inertia.shape[0]
        self._w3 = n == 3
        if n == 3:  # symmetric inverse by cofactors, plain floats
            a, b, c, _, d, e, _, _, f = inertia.ravel().tolist()
            c00 = d * f - e * e
            c01 = c * e - b * f
            c02 = b * e - c * d
            det = a * c00 + b * c01 + c * c02
            k = 1.0 / det
            self._w00 = c00 * k
            self._w01 = c01 * k
            self._w02 = c02 * k
            self._w11 = (a * f - c * c) * k
            self._w12 = (b * c - a * e) * k
            self._w22 = (a * d - b * b) * k
            self._minv = -1.0  # marks "matrix": the numpy path builds it when asked
        else:
            sym = 0.5 * (inertia + inertia.T)
            self._minv = np.linalg.inv(sym)

    def _kernel_minv(self) -> tuple[float, ...] | None:
        """``M⁻¹``'s upper triangle ``(00, 01, 02, 11, 12, 22)`` as derived from the inertia (the
        compiled form's six floats), or None for an inertia that is not 3-D."""
        if not self._w3:
            return None
        return (self._w00, self._w01, self._w02, self._w11, self._w12, self._w22)

    def _minv_n(self, n: int) -> np.ndarray | float:
        """``M⁻¹`` for the numpy path: a scalar ``1/m`` or an ``(n, n)`` matrix."""
        minv = self._minv
        if isinstance(minv, float) and minv < 0.0:  # a 3x3 inverse held as floats
            w = np.array(
                [
                    [self._w00, self._w01, self._w02],
                    [self._w01, self._w11, self._w12],
                    [self._w02, self._w12, self._w22],
                ]
            )
            minv = w
        if isinstance(minv, np.ndarray) and minv.shape[0] != n:
            raise ValueError(
                f"inertia is {minv.shape[0]}x{minv.shape[0]} but the port has n = {n} axes"
            )
        return minv

    def _pull_n(self, f: np.ndarray) -> np.ndarray:
        g = self._pull
        if g is None:
            return f
        if g.shape != f.shape:
            raise ValueError(
                f"pull_dir has {g.shape[0]} entries but the port has n = {f.shape[0]} axes"
            )
        return g

    # ------------------------------------------------------------------ n = 3, floats
    def _kn(self, f, v, e, m):
        ts = self.ts
        n = f.shape[0]
        g = self._pull_n(f)
        minv = self._minv_n(n)

        def mv(x: np.ndarray) -> np.ndarray:
            return minv * x if isinstance(minv, float) else minv @ x

        demand = -e
        ff = float(f @ f)
        vv = float(v @ v)
        gg = float(g @ g)
        gf = float(g @ f)
        c = f.copy()
        d = np.zeros(n)
        a = ao = diss = 0.0
        # ---- stage 1: along f
        if ff > VV_REST:
            fv = float(f @ v)
            p = fv / ff
            vfv = fv * p
            if vfv > VV_REST:
                a = demand / (ts * vfv)
                a = min(a, ff / (ts * float(f @ mv(f))))
                if p > 0.0:
                    a = min(a, 1.0 / p)
                elif gg > VV_REST and gf < 0.0:
                    a = 0.0
                else:
                    nz = f != 0.0
                    with np.errstate(over="ignore"):
                        ratio = float(np.min(m[nz] / np.abs(f[nz]) - 1.0)) / -p
                    a = max(0.0, min(a, ratio))
                s = max(0.0, 1.0 - a * p)
                c = s * f
                d = c - f
                diss = ts * a * vfv
                demand -= diss
        # ---- stages 2 and 3: the walk over the active set
        floor = min(0.0, gf)  # no pull: g·c >= floor
        keep = gg > VV_REST  # stage 2: u ⟂ g, so g·c stays as stage 1 left it
        slack = keep  # stage 3 still to come: spend g·c - floor
        free = np.ones(n, bool)
        # the whole-force bound's state: qd = dᵀM⁻¹d and pd = -v·d, kept up to date per step
        qd = float(d @ mv(d))
        pd = diss / ts
        for _ in range(n + 3):  # <= n saturations, 2 switches, 1 last step
            if demand <= 0.0:
                break
            vf = np.where(free, v, 0.0)
            u = vf
            if keep:
                gfree = np.where(free, g, 0.0)
                ggf = float(gfree @ gfree)
                if ggf > FREE_PULL_EPS * gg:
                    u = vf - (float(gfree @ vf) / ggf) * gfree
                    # Projecting twice: for v nearly along g, the first pass leaves a rounding
                    # error along g of order ulp(|v|), large against the small u; the second
                    # removes it, so that u ⟂ g to ulp(|u|) and both code paths agree.
                    u = u - (float(gfree @ u) / ggf) * gfree
            uu = float(u @ u)
            if uu <= DIRECTION_EPS * vv or uu <= VV_REST:
                if slack:
                    slack = keep = False
                    continue
                break
            mu = mv(u)
            su = float(u @ mu)
            da = demand / (ts * uu)
            da = min(da, uu / (ts * su))
            r = float(d @ mu)
            da = min(da, damper_room(qd, pd, r, su, uu, ts))
            hit = -1
            nz = np.flatnonzero(free & (u != 0.0))
            if nz.size:
                with np.errstate(over="ignore"):
                    room = (m[nz] + np.sign(u[nz]) * c[nz]) / np.abs(u[nz])
                j = int(np.argmin(room))
                if room[j] <= da:
                    da = max(0.0, float(room[j]))
                    hit = int(nz[j])
            lands = False  # stage 3 reaches g·c = floor
            if not keep and gg > VV_REST:
                gu = float(g @ u)
                if gu > 0.0 and (float(g @ c) - floor) <= da * gu:
                    da = max(0.0, (float(g @ c) - floor) / gu)
                    hit = -1
                    lands = True
            c = c - da * u
            d = d - da * u
            qd += (da * su - 2.0 * r) * da
            pd += da * uu
            gained = ts * da * uu
            diss += gained
            demand -= gained
            if ao == 0.0:
                ao = da
            if lands:
                keep = True
                continue
            if hit < 0:
                if slack and demand > 0.0:
                    slack = keep = False
                    continue
                break
            c[hit] = -m[hit] if u[hit] > 0.0 else m[hit]
            d[hit] = c[hit] - f[hit]
            free[hit] = False
        return np.clip(c, -m, m), diss, a, ao
