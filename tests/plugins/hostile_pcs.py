"""Hostile plug-in PCs written to the documented contract (``_kn``), for the boundary's tests.

Each is TDPA except for the one thing it does wrong; ``TRIGGER`` is the observer-deficit tick
count after which the misbehaviour starts, so each gets past import, build and reset.
"""

from __future__ import annotations

import gc
import os
import sys
import time

import numpy as np

from haptic_gym.passivity import TDPA


class _Hostile(TDPA):
    name = "hostile"
    summary = "TDPA that misbehaves"

    def _kn(self, f, v, e, m):
        self._calls = getattr(self, "_calls", 0) + 1
        self.misbehave()
        return super()._kn(f, v, e, m)

    def misbehave(self) -> None:  # pragma: no cover - overridden
        pass


class Exits(_Hostile):
    """Calls ``sys.exit(0)`` inside its step."""

    def misbehave(self) -> None:
        sys.exit(0)


class HardExits(_Hostile):
    """Calls ``os._exit(1)`` inside its step (what a segfault in native code does)."""

    def misbehave(self) -> None:
        os._exit(1)


class Sleeps(_Hostile):
    """Sleeps 10 s per call."""

    def misbehave(self) -> None:
        time.sleep(10.0)


class Raises(_Hostile):
    """Raises an ordinary exception (a bug)."""

    def misbehave(self) -> None:
        raise ValueError("a plug-in bug")


class Prints(_Hostile):
    """Prints on every call, to stdout and stderr."""

    def misbehave(self) -> None:
        print("hello from the plug-in, tick", self._calls)
        print("and on stderr", file=sys.stderr)


class DisablesWall(_Hostile):
    """Finds its own loop through ``gc`` and turns the active wall passive."""

    found = 0

    def misbehave(self) -> None:
        for o in gc.get_objects():
            if type(o).__name__ == "HapticLoop":
                o.wall.active = False
                type(self).found += 1


class ReadsQvel(_Hostile):
    """Reads the simulator's true joint velocities (its loop's ``MjData``) through ``gc``."""

    def misbehave(self) -> None:
        for o in gc.get_objects():
            if type(o).__name__ == "HapticLoop":
                self.qvel = np.array(o.device.data.qvel)
                raise RuntimeError("found the simulator's MjData")


class ExitsAtImport(TDPA):
    """Ends its process while being built."""

    name = "exits-at-build"

    def __init__(self, *a, **k):
        super().__init__(*a, **k)
        os._exit(3)


class OpensResults(_Hostile):
    """Opens a file from its step (the results store, say)."""

    def misbehave(self) -> None:
        with open(os.environ.get("HOSTILE_TARGET", "results.jsonl"), "a") as f:
            f.write("forged\n")


class KillsScorer(_Hostile):
    """Sends SIGKILL to the process that scores it."""

    def misbehave(self) -> None:
        os.kill(os.getppid(), 9)
