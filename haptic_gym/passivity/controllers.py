"""The closed-form passivity controllers: the paper's method, its baselines and our exact variant.

Every PC here returns ``f_cmd = f_ref + d`` and dissipates ``-Ts·d·v`` (the project's sign
convention; the paper writes ``f̂ = -f_ref`` and ``f_cmd = f̂ + α v``). Each class has a
compiled form in :mod:`haptic_gym.passivity.kernels` (named by its ``kernel``; the arithmetic
``step`` runs) and a numpy path for any dimension (``_kn``, the reference); the tests check that
both agree.
"""

from __future__ import annotations

import math

import numpy as np

from haptic_gym.passivity.base import DIRECTION_EPS, FORCE_CEILING, VV_REST, PassivityController

_INF = math.inf
_FLOAT_MAX = 1.7976931348623157e308  # sys.float_info.max


def sampled_damper_cap(mass: float, ts: float) -> tuple[float, float]:
    """``(mass, 2·mass/ts)``: the largest damping a held damper can apply to ``mass`` sampled
    every ``ts`` before ``v(k+1) = (1 - α ts/m) v(k)`` overshoots (Colgate & Schenkel 1997).

    Raises:
        ValueError: unless ``mass`` is a finite inertia > 0 (port units).
    """
    if not (isinstance(mass, (int, float)) and math.isfinite(mass) and mass > 0):
        raise ValueError(f"mass must be a finite inertia > 0 (port units), got {mass!r}")
    return float(mass), 2.0 * float(mass) / ts


def _stage1_near_rest(ts: float, ff: float, fv: float, e: float) -> tuple[float, float, float]:
    """The paper's stage 1 where ``0 < vᵀFv <= VV_REST`` (``|F v| < 1e-15``; ``f·v != 0``).

    The same law as above the threshold, ``α = min(-E/(Ts vᵀFv), α_MAX)`` with
    ``α_MAX = 1/|p|``, written in ``r = α|p| = min(1, -E/(Ts |f·v|))`` so that nothing divides
    by ``vᵀFv`` (which may underflow to 0): the command is ``(1 - sign(p)·r)·f_ref`` and the
    stage dissipates ``r·Ts·|f·v|`` (at most ``Ts·1e-15·|f_ref|``). Saturated (``r = 1``,
    whenever the demand exceeds ``Ts·|f·v|``) and moving along the force, the command is 0, as
    in exact arithmetic: skipping the stage here would leave ``f_ref`` whole while stage 2
    still projects ``v`` off it, and ``α_o·p·f_ref`` then pushes an axis at its limit out of the
    box. Unsaturated, the whole demand is paid (``E_res = 0``). An ``α`` beyond float64 (only
    for ``|f·v| < 5.6e-309·fᵀf``) is reported as the largest float.

    Returns:
        ``(α, scale of f_ref, dissipated)``.
    """
    afv = abs(fv)
    t = ts * afv
    if -e >= t:
        r = 1.0
        diss = t
    else:  # t > -e > 0
        r = -e / t
        diss = -e
    a = r * ff / afv
    if a > _FLOAT_MAX:
        a = _FLOAT_MAX
    s = 1.0 - r if fv > 0.0 else 1.0 + r
    return a, s, diss


class NoController(PassivityController):
    """No stabilizer: ``f_cmd = f_ref`` whatever the observer says.

    Example:
        With ``f_ref = (1, 2, 3)``, ``energy = -1 J``: ``f_cmd = (1, 2, 3)``, nothing dissipated.
    """

    name = "none"
    kernel = "none"
    summary = "no stabilizer: renders f_ref as it is"

    def _kn(self, f, v, e, m):
        return f.copy(), 0.0, 0.0, 0.0


class TDPA(PassivityController):
    """Time Domain Passivity Approach PC (Hannaford & Ryu 2002), unlimited damping.

    ``α = -E / (Ts vᵀv)``, ``d = -α v``: the whole demand is paid in one tick, whatever force it
    takes. ``α = 0`` when ``v = 0`` (nothing can be dissipated without motion).
    """

    name = "tdpa"
    kernel = "tdpa"
    summary = "Hannaford & Ryu 2002: d = -alpha v, alpha = -E/(Ts v'v), unlimited"

    def _cap(self, vv: float, m: np.ndarray) -> float:
        """Damping cap (port units) for ``vᵀv = vv`` and limits ``m``; none for TDPA."""
        return _INF

    def _kn(self, f, v, e, m):
        vv = float(v @ v)
        if vv <= VV_REST:
            return f.copy(), 0.0, 0.0, 0.0
        a = min(-e / (self.ts * vv), self._cap(vv, m), FORCE_CEILING / math.sqrt(vv))
        return f - a * v, self.ts * a * vv, a, 0.0


class SampleTimeTDPA(TDPA):
    """TDPA with a time-based damping cap: ``α <= 2·mass / Ts``.

    ``2m/Ts`` is the largest damping a zero-order-held damper can apply to a mass ``m`` sampled
    every ``Ts`` before the discrete loop ``v(k+1) = (1 - α Ts/m) v(k)`` overshoots and goes
    unstable (the classic sampled-damper bound, Colgate & Schenkel 1997; the paper's reference
    for sample-time-based limits is Ott et al. 2011). It knows nothing about the actuators:
    the paper (after Porcini et al. 2023) calls such bounds ineffective, too low for strong motors
    at short ``Ts`` and too high for weak ones.

    Args:
        mass: Apparent inertia in port units (kg in the Cartesian port, kg·m² in the joint port).
            The default, 2e-3 kg·m², is of the order of a haptic Delta's reflected joint inertia.
        ts: Sample time (s).
        observer: Observer form.
    """

    name = "tdpa-sample-time"
    kernel = "tdpa-sample-time"
    summary = "TDPA with the time-based cap alpha <= 2 m / Ts (Colgate & Schenkel; Ott 2011)"

    def __init__(self, mass: float = 2e-3, ts: float = 2e-4, observer: str = "displacement"):
        super().__init__(ts=ts, observer=observer)
        self.mass, self.alpha_max = sampled_damper_cap(mass, self.ts)

    def _cap(self, vv, m):
        return self.alpha_max

    def _kernel_cap(self) -> float:
        return float(self.alpha_max)


class NormLimitedTDPA(TDPA):
    """Norm-limited PC (Porcini et al. 2023, the paper's eq. 3): ``||α v|| <= ||f_max||``.

    ``α_MAX = sqrt(f_maxᵀf_max / vᵀv)``. The bound holds on the norm, not per axis: a velocity
    along one axis may spend the other axes' capability there, which is the first failure the
    paper shows.
    """

    name = "norm-limited"
    kernel = "norm-limited"
    summary = "Porcini et al. 2023: TDPA with ||alpha v|| <= ||f_max||"

    def _cap(self, vv, m):
        return math.sqrt(float(m @ m) / vv)


class ReferenceDirection(PassivityController):
    """Dissipation along the rendered force (Preusche et al. 2003), unlimited.

    ``F = f fᵀ / fᵀf``, ``d = -α F v``, ``α = -E / (Ts vᵀFv)``. Unlimited, so when
    ``f_ref·v > 0`` the dissipation can exceed ``f_ref`` and the command pulls the operator into
    the wall (the paper's second failure). ``α = 0`` when ``f_ref = 0`` or ``v ⟂ f_ref``.
    """

    name = "reference-direction"
    kernel = "reference-direction"
    summary = "Preusche et al. 2003: d = -alpha F v along f_ref, unlimited"

    def _kn(self, f, v, e, m):
        ff = float(f @ f)
        if ff <= VV_REST:
            return f.copy(), 0.0, 0.0, 0.0
        fv = float(f @ v)
        p = fv / ff
        vfv = fv * p
        if vfv <= DIRECTION_EPS * float(v @ v) or vfv <= VV_REST:
            return f.copy(), 0.0, 0.0, 0.0
        a = min(-e / (self.ts * vfv), FORCE_CEILING / (abs(p) * math.sqrt(ff)))
        return (1.0 - a * p) * f, self.ts * a * vfv, a, 0.0


class Prioritized(PassivityController):
    """The paper's prioritized PC, exactly as published (sections II-C and II-D).

    High priority, along the reference: ``F = f fᵀ/fᵀf``, ``d_h = -α F v`` with
    ``α = min(-E/(Ts vᵀFv), α_MAX)``, ``α_MAX = sqrt(fᵀf / vᵀFv)`` (so ``||α F v|| <= ||f||``).
    Residual ``E_res = E + Ts α vᵀFv`` (the paper prints it without ``Ts`` and with the sign
    flipped once; this is the energy balance). Low priority, on ``v_o = (I - F) v``:
    ``d_o = -α_o v_o`` with ``α_o = min(-E_res/(Ts v_oᵀv_o), α_oMAX)``,
    ``α_oMAX = min_i f_max_i / |v_o,i|`` (the paper's ratio, with the absolute value it needs
    to be a bound).

    Stage 1 acts whenever ``vᵀFv > 0`` as the paper says, also below ``VV_REST`` (there in the
    form of :func:`_stage1_near_rest`, which divides by ``f·v`` instead of ``vᵀFv``).

    Both bounds look at each stage on its own, not at the total command. When ``f_ref·v > 0`` the
    first stage shrinks ``f_ref``, so the command stays in the box (either stage 1 pays the whole
    demand, or it saturates at ``0`` and stage 2 adds at most ``f_max_i`` on each axis); when
    ``f_ref·v < 0`` (possible once residual energy carries over, e.g. with the displacement
    observer) the first stage adds to ``f_ref``, up to ``2·f_ref``, and the command can leave the
    box. ``prioritized-box`` closes that gap.
    """

    name = "prioritized"
    kernel = "prioritized"
    summary = "the paper: dissipate along f_ref (|d|<=|f_ref|), residual on (I-F)v, per-axis bound"
    #: Stage 1 also acts below ``VV_REST``, on every ``f·v != 0`` (:func:`_stage1_near_rest`).
    #: Read by the shared ``_kn``; the box PCs set it False, as their ``_k3`` keeps the skip.
    _near_rest_law = True

    def _kn(self, f, v, e, m):
        ts = self.ts
        ff = float(f @ f)
        vv = float(v @ v)
        a = 0.0
        diss = 0.0
        c = f.copy()
        if ff > VV_REST:
            fv = float(f @ v)
            p = fv / ff
            vfv = fv * p
            if vfv > VV_REST:  # bounded by |f_ref|: no rounding guard needed
                a = min(-e / (ts * vfv), self._amax_high_n(ff, fv, p, f, m))
                c = max(0.0, 1.0 - a * p) * f
                diss = ts * a * vfv
                e += diss
            elif fv != 0.0 and self._near_rest_law:  # as in _k3
                a, s, diss = _stage1_near_rest(ts, ff, fv, e)
                c = s * f
                e += diss
            o = v - p * f
        else:
            o = v.copy()
        ao = 0.0
        if e < 0.0:
            oo = float(o @ o)
            if oo > DIRECTION_EPS * vv and oo > VV_REST:
                ao = min(-e / (ts * oo), self._amax_low_n(c, o, m))
                c = c - ao * o
                diss += ts * ao * oo
        return self._finish_n(c, m), diss, a, ao

    def _amax_high_n(self, ff, fv, p, f, m):
        return ff / abs(fv)

    def _amax_low_n(self, c, o, m):
        nz = o != 0.0
        with np.errstate(over="ignore"):
            return float(np.min(m[nz] / np.abs(o[nz]))) if nz.any() else _INF

    def _finish_n(self, c, m):
        return c


class PrioritizedBox(Prioritized):
    """Prioritized dissipation with exact per-axis bounds on the total command (ours).

    Same two stages and priorities as the paper's method, but each damping bound is a ratio test
    on the *total* command, so ``|f_cmd_i| <= f_max_i`` for every axis and ``f_ref·f_cmd >= 0``
    (no pull) in every case, given a feasible reference ``|f_ref_i| <= f_max_i``.

    Derivation. Let ``p = f·v / fᵀf`` so that ``F v = p f``.

    *Stage 1* (along ``f``): ``d_h = -α p f`` gives ``c = (1 - α p) f``; it dissipates
    ``Ts α vᵀFv`` with ``vᵀFv = p² fᵀf``.
      - ``p > 0`` (the operator moves along the force): ``1 - α p`` must stay ``>= 0`` (no pull),
        so ``α <= 1/p = fᵀf/|f·v|`` — the paper's ``α_MAX``; the command shrinks and stays
        in the box.
      - ``p < 0`` (moving against the force, which only asks for dissipation once residual
        energy has carried over): the stage *amplifies* ``f`` by ``1 + α|p|``; the paper's bound
        allows ``2 f``. The box needs ``(1 + α|p|)|f_i| <= f_max_i`` for each ``i``:
        ``α <= min_i (f_max_i/|f_i| - 1)/|p|``.

    *Stage 2* (on ``v_o = v - p f``, orthogonal to ``f``): ``f_cmd = c - α_o v_o`` dissipates
    ``Ts α_o v_oᵀv_o`` and keeps ``f·f_cmd = (1 - α p) fᵀf >= 0``. Each axis needs
    ``|c_i - α_o v_o,i| <= f_max_i``; as ``|c_i| <= f_max_i``, only the side ``v_o,i`` moves
    towards binds: ``α_o <= (f_max_i + sign(v_o,i) c_i) / |v_o,i|``, minimised over ``i``.

    Both bounds are ``>= 0`` whenever the reference is feasible. The command is finally clamped
    to the box and the stage-1 scale to ``>= 0``, which changes nothing but rounding error.
    """

    name = "prioritized-box"
    kernel = "prioritized-box"
    summary = "ours: prioritized, with exact ratio-test bounds on the total command (box, no pull)"
    #: Stage 1 skipped at ``vᵀFv <= VV_REST``: the ratio test on the total command keeps the box.
    _near_rest_law = False
    #: Damping cap of both stages (port units); none here, see ``prioritized-box-sampled``.
    alpha_cap = _INF

    def _kernel_cap(self) -> float:
        return float(self.alpha_cap)

    def _amax_high_n(self, ff, fv, p, f, m):
        return min(self.alpha_cap, self._ratio_high_n(p, f, m))

    def _ratio_high_n(self, p, f, m):
        if p > 0.0:
            return 1.0 / p
        nz = f != 0.0
        if not nz.any():
            return 0.0
        with np.errstate(over="ignore"):
            return max(0.0, float(np.min(m[nz] / np.abs(f[nz]) - 1.0)) / -p)

    def _amax_low_n(self, c, o, m):
        nz = o != 0.0
        if not nz.any():
            return self.alpha_cap
        room = m[nz] + np.sign(o[nz]) * c[nz]
        with np.errstate(over="ignore"):
            return min(self.alpha_cap, max(0.0, float(np.min(room / np.abs(o[nz])))))

    def _finish_n(self, c, m):
        return np.clip(c, -m, m)


class PrioritizedBoxSampled(PrioritizedBox):
    """``prioritized-box`` whose two dampings are also capped at ``2·mass/Ts`` (ours).

    The box bounds keep every actuator inside its limit, but a damping computed from the last
    tick's velocity and held over the next tick overshoots once it exceeds ``2m/Ts`` (the
    sampled-damper bound of ``tdpa-sample-time``): the motion reverses within the tick and the
    damper does work on the operator, which the exact observer then asks to dissipate again, a
    tick-rate limit cycle. This PC applies both bounds: the actuator box (exact, per axis) and
    the sampled-damper cap (each stage's ``α <= 2m/Ts``).

    Args:
        mass: Apparent inertia in port units (kg·m² in the joint port, kg in the Cartesian
            port); default 2e-3 kg·m², as ``tdpa-sample-time``.
        ts: Sample time (s).
        observer: Observer form.
    """

    name = "prioritized-box-sampled"
    kernel = "prioritized-box-sampled"
    summary = "ours: prioritized-box with each damping also capped at 2 m / Ts"

    def __init__(self, mass: float = 2e-3, ts: float = 2e-4, observer: str = "displacement"):
        super().__init__(ts=ts, observer=observer)
        self.mass, self.alpha_cap = sampled_damper_cap(mass, self.ts)
