"""``python -m haptic_gym``: the ``haptic-gym`` command."""

import sys

from haptic_gym.cli import main

sys.exit(main())
