"""Operators that drive the hand target: the protocol, scripted operators, trained ones."""

from haptic_gym.operators.base import Operator, ScriptedOperator
from haptic_gym.operators.scripted import (
    SCRIPTED,
    ApproachHold,
    ContactCompare,
    SlideAnisotropic,
    SmoothRandom,
    Tap,
    make_operator,
)
from haptic_gym.operators.trained import (
    TrainedOperator,
    UnsafeCheckpointWarning,
    list_agents,
    load_agent,
    load_operator,
)

__all__ = [
    "SCRIPTED",
    "ApproachHold",
    "ContactCompare",
    "Operator",
    "ScriptedOperator",
    "SlideAnisotropic",
    "SmoothRandom",
    "Tap",
    "TrainedOperator",
    "UnsafeCheckpointWarning",
    "list_agents",
    "load_agent",
    "load_operator",
    "make_operator",
]
