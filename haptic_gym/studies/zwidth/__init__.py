"""Z-width maps (Colgate & Brown 1994): the K × B range each PC renders stably (``docs/zwidth.md``).

* :mod:`.criterion`: the stability criterion of one episode (pure, on a trace);
* :mod:`.grid`: grid defaults and parsing, update rates, a point's string, the stable area;
* :mod:`.episode`: the standard operator (tap, press, slide) on one point, the worker's function;
* :mod:`.sweep`: the sweep on the run harness's pool and results store (:mod:`haptic_gym.harness`),
  reports and figures;
* :mod:`.spectrum`: the commanded-force spectrum of each PC on one contact cell.
"""
