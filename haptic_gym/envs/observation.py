"""The observation layout of ``HapticWall-v0``: indices, units and bounds.

Defined here, by the env, and read by the operators (:mod:`haptic_gym.operators`); the table
is in :class:`haptic_gym.envs.haptic_wall.HapticWallEnv`'s docstring.

| index | observation | unit | bound |
|---|---|---|---|
| :data:`OBS_POS` 0-2 | handle position x, y, z | m | ±0.5 |
| :data:`OBS_VEL` 3-5 | handle velocity | m/s | ±20 |
| :data:`OBS_FORCE` 6-8 | force rendered on the operator | N | ±500 |
| :data:`OBS_TARGET` 9-11 | hand target position | m | ±0.5 |
| :data:`OBS_CONTACT` 12 | contact flag | 0/1 | [0, 1] |
"""

from __future__ import annotations

import numpy as np

#: Length of an observation.
OBS_SIZE = 13
OBS_POS = slice(0, 3)  #: handle position (m)
OBS_VEL = slice(3, 6)  #: handle velocity (m/s)
OBS_FORCE = slice(6, 9)  #: force rendered on the operator (N)
OBS_TARGET = slice(9, 12)  #: hand target position (m)
OBS_CONTACT = 12  #: contact flag (1.0: handle below the wall surface)
#: The rendered force along the wall normal ``+z`` (N), ``obs[OBS_FORCE][2]``.
OBS_FORCE_NORMAL = 8

#: Upper bounds of the observation (values are clipped to them).
OBS_HIGH: np.ndarray = np.array([0.5] * 3 + [20.0] * 3 + [500.0] * 3 + [0.5] * 3 + [1.0])
#: Lower bounds of the observation.
OBS_LOW: np.ndarray = np.concatenate([-OBS_HIGH[:OBS_CONTACT], [0.0]])
OBS_HIGH.flags.writeable = False
OBS_LOW.flags.writeable = False
