"""Hypothesis strategies for one tick of PC inputs (shared by the passivity tests)."""

import numpy as np
from hypothesis import strategies as st

TS = 2e-4


@st.composite
def ticks(draw, n=None, min_n=1, max_n=7, feasible=True):
    """(f_ref, v, energy, f_max): feasible reference, anisotropic limits, negative energy."""
    n = draw(st.integers(min_n, max_n)) if n is None else n
    fin = {"allow_nan": False, "allow_infinity": False}
    f_max = np.array(draw(st.lists(st.floats(0.1, 100.0, **fin), min_size=n, max_size=n)))
    u = np.array(draw(st.lists(st.floats(-1.0, 1.0, **fin), min_size=n, max_size=n)))
    f_ref = u * f_max if feasible else u * f_max * 3.0
    v = np.array(
        draw(
            st.lists(st.one_of(st.just(0.0), st.floats(-10.0, 10.0, **fin)), min_size=n, max_size=n)
        )
    )
    energy = -draw(st.floats(1e-9, 1.0, **fin))
    return f_ref, v, energy, f_max
