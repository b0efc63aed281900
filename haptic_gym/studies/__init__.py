"""Studies of the simulator and the controllers, apart from the leaderboard.

* :mod:`.convergence`: does a physics setting give the numbers a refined simulation gives (the
  study that chose the default physics; ``haptic-gym bench convergence``);
* :mod:`.analytic`: the simulator's analytic checks on the 1-DoF slider (Colgate & Schenkel's
  passivity bound, Hulin's delay bound; ``haptic-gym bench analytic``);
* :mod:`.zwidth`: Z-width maps over the wall's K × B and the force spectrum of one cell
  (``haptic-gym zwidth``, ``haptic-gym spectrum``; ``docs/zwidth.md``).

The convergence study and the Z-width sweep run their episodes on :mod:`haptic_gym.harness`, as
the leaderboard does.
"""
