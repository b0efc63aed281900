"""The 5 kHz tick as one compiled kernel (numba), MuJoCo stepped through its C API.

:func:`run_kernel` runs ``n`` ticks without returning to Python: encoders, velocity estimate,
FK/Jacobian (:func:`haptic_gym.device.kinematics.fk_jac`, compiled from the same source), the
wall, the port mapping and feasible reference, the PC
(:func:`haptic_gym.passivity.kernels.pc_step`), saturation, delay and amplifier lag, the trace
row, and ``mj_step`` called through ``ctypes`` on the model's and data's addresses. It mirrors
:func:`haptic_gym.loop.tick.run_python` operation for operation, so the two give the same
trajectory (the tests hold them to 1e-12 over whole episodes for every built-in PC, both
observers and both ports).

Layouts (float64 unless noted; indices are the module constants below):

* ``cfg``: constants of a run (geometry, wall, limits, sensing, target velocity);
* ``idx`` (int64): qpos addresses of the three actuated hinges and the three platform slides;
* ``st``: state carried between runs (angles, velocity, held torque, amplifier, rings'
  positions, energies, target, last results), read and written in place;
* ``hist`` (nw × 3) and ``pend`` (nd × 3): the least-squares window and the delay ring;
* ``acc``: the run's accumulators (ticks, contact, violation, pull, scaled ticks, excess,
  dissipation, peak penetration, divergence code), written by the kernel.

numba is optional: :data:`AVAILABLE` is ``False`` without it and the loop runs its Python tick.
The first call compiles (about 10-20 s); ``cache=True`` keeps the machine code on disk (next to
this file, or under ``NUMBA_CACHE_DIR``), so later processes load it in about a second.
"""

from __future__ import annotations

import ctypes
import math
import os

import numpy as np

from haptic_gym.device import kinematics as _kin
from haptic_gym.passivity import kernels as _pck

try:
    import numba
except ImportError:  # optional
    numba = None

AVAILABLE: bool = numba is not None and _pck.AVAILABLE

# ---------------------------------------------------------------- cfg layout
C_KIN = 0  # 9 geometry constants
C_ZW, C_KW, C_BW, C_UNI = 9, 10, 11, 12
C_LIM = 13  # 3
C_LT = 16  # 3 (limits × (1 + EXCESS_TOL))
C_IL = 19  # 3 (1 / limits)
C_PULL = 22
C_CART = 23
C_RES = 24  # encoder quantum (0: exact)
C_FILT, C_LP, C_LSQ = 25, 26, 27
C_AMP, C_AMP_A, C_AMP_G = 28, 29, 30
C_TS, C_INV_TS, C_NSUB = 31, 32, 33
C_TV = 34  # 3: target velocity (m/s)
C_MOVING = 37
C_HOME = 38  # 3
CFG_SIZE = 41
# ---------------------------------------------------------------- st layout
S_P = 0  # 3 true angles of the last read
S_O = 3  # 3 encoder angles of the last read
S_W = 6  # 3 velocity estimate
S_H = 9  # 3 torque applied over the last tick
S_XP = 12  # 3 handle position of the last tick (FK)
S_FH = 15  # 3 Cartesian force applied over the last tick
S_ETRUE = 18
S_TICK = 19
S_TGT = 20  # 3 hand target
S_Y = 23  # 3 amplifier output at the end of the last tick
S_HI = 26  # lsq ring position
S_PI = 27  # delay ring position
S_K = 28  # 3 last commanded torque
S_PEN = 31
S_ALPHA, S_ALPHA_O, S_E_AFTER = 32, 33, 34
S_TN = 35  # trace rows written
ST_SIZE = 36
# ---------------------------------------------------------------- acc layout
A_DONE, A_CONTACT, A_VIOL, A_INV, A_SCALED = 0, 1, 2, 3, 4
A_EXCESS, A_DISS, A_MAXPEN, A_DIVERGED, A_OVERFLOW = 5, 6, 7, 8, 9
ACC_SIZE = 10
#: Divergence codes of ``acc[A_DIVERGED]``.
DIVERGED_REASONS = {
    1: "non-finite joint angles",
    2: "device left the workspace (no FK solution)",
    3: "the PC refused its input",
}


def _mj_step_fn():
    """``mj_step(const mjModel*, mjData*)`` of the loaded MuJoCo library, through ctypes."""
    import mujoco

    folder = os.path.dirname(mujoco.__file__)
    names = sorted(f for f in os.listdir(folder) if f.startswith("libmujoco.so"))
    if not names:  # other platforms: the symbol is in the extension's process image
        lib = ctypes.CDLL(None)
    else:
        lib = ctypes.CDLL(os.path.join(folder, names[-1]))
    fn = lib.mj_step
    fn.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
    fn.restype = None
    return fn


MJ_STEP = _mj_step_fn() if AVAILABLE else None

if AVAILABLE:
    _fk_jac = numba.njit(cache=True, inline="always")(_kin.fk_jac)
    _pc_step = _pck.pc_step
    _njit = numba.njit(cache=True)
else:  # pragma: no cover - the loop does not call the kernel without numba
    _fk_jac = _kin.fk_jac
    _pc_step = _pck.pc_step

    def _njit(f):
        return f
