"""``python -m haptic_gym.cli``: the ``haptic-gym`` command (as ``python -m haptic_gym``)."""

import sys

from haptic_gym.cli import main

sys.exit(main())
