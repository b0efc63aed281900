"""Passivity controllers (PCs) of the Time Domain Passivity Approach, dimension-free.

Needs numpy only; ``qp`` and :func:`physical_limit_lp` also use scipy.

Example:
    >>> import numpy as np
    >>> from haptic_gym.passivity import make_controller
    >>> pc = make_controller("prioritized-box")
    >>> r = pc.dissipate(np.array([0, 0, 10.0]), np.array([0, 0, 0.1]), -1e-4, np.full(3, 20.0))
    >>> round(r.dissipated, 10), r.f_cmd.round(3).tolist()
    (0.0001, [0.0, 0.0, 9.5])

Sign convention: ``f_cmd = f_ref + d`` renders on the operator, the PC dissipates
``-Ts·d·v``; see :mod:`haptic_gym.passivity.observer`.
"""

from haptic_gym.passivity.active_set import PrioritizedActiveSet
from haptic_gym.passivity.base import KEEP, PassivityController, check_inputs
from haptic_gym.passivity.controllers import (
    TDPA,
    NoController,
    NormLimitedTDPA,
    Prioritized,
    PrioritizedBox,
    PrioritizedBoxSampled,
    ReferenceDirection,
    SampleTimeTDPA,
)
from haptic_gym.passivity.observer import EnergyObserver
from haptic_gym.passivity.oracle import physical_limit, physical_limit_lp
from haptic_gym.passivity.qp import QPController, max_dissipation_no_pull
from haptic_gym.passivity.registry import (
    ENTRY_POINT_GROUP,
    controller_class,
    list_controllers,
    make_controller,
    register_controller,
)
from haptic_gym.passivity.result import Dissipation

for _cls in (
    NoController,
    TDPA,
    SampleTimeTDPA,
    NormLimitedTDPA,
    ReferenceDirection,
    Prioritized,
    PrioritizedBox,
    PrioritizedBoxSampled,
    PrioritizedActiveSet,
    QPController,
):
    register_controller(_cls.name, _cls)
del _cls

#: The built-in controllers, in the order tables list them.
BUILTIN = (
    "none",
    "tdpa",
    "tdpa-sample-time",
    "norm-limited",
    "reference-direction",
    "prioritized",
    "prioritized-box",
    "prioritized-box-sampled",
    "prioritized-active-set",
    "qp",
)

__all__ = [
    "BUILTIN",
    "ENTRY_POINT_GROUP",
    "KEEP",
    "TDPA",
    "Dissipation",
    "EnergyObserver",
    "NoController",
    "NormLimitedTDPA",
    "PassivityController",
    "Prioritized",
    "PrioritizedActiveSet",
    "PrioritizedBox",
    "PrioritizedBoxSampled",
    "QPController",
    "ReferenceDirection",
    "SampleTimeTDPA",
    "check_inputs",
    "controller_class",
    "list_controllers",
    "make_controller",
    "max_dissipation_no_pull",
    "physical_limit",
    "physical_limit_lp",
    "register_controller",
]
