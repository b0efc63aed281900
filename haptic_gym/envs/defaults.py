"""The env's defaults that the command line reads too, in a module that imports nothing (so
``haptic-gym``'s parser does not load the loop and MuJoCo to learn them)."""

#: The stabilizer an env runs unless told otherwise (``gym.make``, ``haptic-gym run``): our
#: prioritized-active-set (first on the leaderboard under both sensing presets: no limit
#: violation, no pull in the wall's frame; README, "The leaderboard").
DEFAULT_CONTROLLER = "prioritized-active-set"
