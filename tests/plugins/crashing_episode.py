"""A physics-free episode function whose ``bad`` controller kills its worker on even seeds
(what a segfault in native code, or a trusted plug-in's ``os._exit``, does)."""

from __future__ import annotations

import os


def episode(controller: str, scenario: str, seed: int, device: str, duration: float) -> dict:
    if controller == "bad" and seed % 2 == 0:
        os._exit(1)
    return {"x": float(seed) + (10.0 if controller == "good2" else 0.0)}
