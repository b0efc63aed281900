"""Registry, plug-in loading and bad input."""

from importlib import metadata

import numpy as np
import pytest

import haptic_gym.passivity.registry as reg
from haptic_gym.passivity import (
    BUILTIN,
    PassivityController,
    Prioritized,
    controller_class,
    list_controllers,
    make_controller,
    register_controller,
)


def test_builtin_names_are_exactly_the_documented_ones():
    assert BUILTIN == (
        "none",
        "tdpa",
        "tdpa-sample-time",
        "norm-limited",
        "reference-direction",
        "prioritized",
        "prioritized-box",
        "prioritized-box-sampled",
        "prioritized-active-set",
        "qp",
    )
    assert list_controllers()[: len(BUILTIN)] == list(BUILTIN)
    for name in BUILTIN:
        assert make_controller(name).name == name


def test_duplicate_names_are_refused():
    with pytest.raises(ValueError, match="already registered"):
        register_controller("prioritized", Prioritized)


def test_unknown_name_lists_the_known_ones():
    with pytest.raises(ValueError) as info:
        make_controller("prioritised")
    for name in BUILTIN:
        assert name in str(info.value)


def test_import_path_and_instances():
    pc = make_controller("haptic_gym.passivity.controllers:PrioritizedBox", ts=1e-3)
    assert pc.name == "prioritized-box" and pc.ts == 1e-3
    assert make_controller(pc) is pc
    with pytest.raises(ValueError, match="cannot import"):
        make_controller("no_such_pkg.mod:Thing")
    with pytest.raises(ValueError, match="no attribute"):
        make_controller("haptic_gym.passivity:Nope")
    with pytest.raises(TypeError, match="dissipate"):
        make_controller("numpy:ndarray")


def test_decorator_registration_and_not_a_controller():
    @register_controller("test-halving")
    class Halving(PassivityController):
        def _kn(self, f, v, e, m):
            return 0.5 * f, 0.0, 0.0, 0.0

    try:
        assert "test-halving" in list_controllers()
        assert controller_class("test-halving") is Halving
        r = make_controller("test-halving").dissipate(np.ones(4), np.ones(4), -1.0, np.ones(4))
        np.testing.assert_array_equal(r.f_cmd, 0.5 * np.ones(4))
    finally:
        reg._REGISTRY.pop("test-halving")
    with pytest.raises(TypeError):
        register_controller("test-bad", int)


def test_entry_point_group_is_loaded(monkeypatch):
    ep = metadata.EntryPoint(
        name="plugin-pc",
        value="haptic_gym.passivity.controllers:NoController",
        group=reg.ENTRY_POINT_GROUP,
    )
    broken = metadata.EntryPoint(
        name="broken-pc", value="no_such_module:X", group=reg.ENTRY_POINT_GROUP
    )
    monkeypatch.setattr(reg.metadata, "entry_points", lambda group: [ep, broken])
    monkeypatch.setattr(reg, "_entry_points_loaded", False)
    try:
        assert "plugin-pc" in list_controllers()
        assert make_controller("plugin-pc").dissipate([1.0], [1.0], -1.0, [1.0]).dissipated == 0
        with pytest.raises(ValueError, match="plug-in failed to load"):
            make_controller("broken-pc")
    finally:
        reg._REGISTRY.pop("plugin-pc", None)
        reg._BROKEN.pop("broken-pc", None)


GOOD = (np.array([1.0, 0.0, 2.0]), np.array([0.1, 0.2, 0.3]), -1e-3, np.array([5.0, 5.0, 5.0]))


@pytest.mark.parametrize("name", BUILTIN)
@pytest.mark.parametrize(
    ("index", "bad", "match"),
    [
        (0, np.array([np.nan, 0, 1]), r"f_ref\[0\] = nan"),
        (1, np.array([0, np.inf, 1]), r"v\[1\] = inf"),
        (2, float("nan"), "energy must be finite"),
        (3, np.array([5.0, 0.0, 5.0]), r"f_max\[1\] = 0.0"),
        (3, np.array([5.0, -1.0, 5.0]), r"f_max\[1\] = -1.0"),
        (1, np.array([0.1, 0.2]), "same shape"),
        (0, np.zeros((3, 1)), "1-D"),
        (0, "abc", "1-D array of numbers"),
    ],
)
def test_bad_input_names_the_value(name, index, bad, match):
    args = list(GOOD)
    args[index] = bad
    pc = make_controller(name)
    with pytest.raises(ValueError, match=match):
        pc.dissipate(*args)
    if index != 2:  # step() has no energy argument
        step_args = [args[0], args[1], args[3]]
        with pytest.raises(ValueError, match=match):
            pc.step(*step_args)


@pytest.mark.parametrize("name", BUILTIN)
def test_defined_results_for_degenerate_input(name):
    """f_ref = 0: no direction, the reference-aligned stage is skipped; v = 0: nothing can be
    dissipated (the demand stays); energy >= 0: f_ref is rendered untouched."""
    pc = make_controller(name)
    m = np.full(3, 5.0)
    r = pc.dissipate(np.zeros(3), np.zeros(3), -1.0, m)
    np.testing.assert_array_equal(r.f_cmd, np.zeros(3))
    assert r.dissipated == 0.0 and r.residual == 1.0
    r = pc.dissipate(np.zeros(3), np.array([0.0, 0.0, 1.0]), -1e-4, m)
    if name in ("reference-direction", "none"):
        assert r.dissipated == 0.0
    else:
        assert r.dissipated > 0.0  # the orthogonal / plain damping still works
    r = pc.dissipate(np.ones(3), np.ones(3), 0.0, m)
    np.testing.assert_array_equal(r.f_cmd, np.ones(3))


def test_step_result_is_reused_and_copy_detaches():
    pc = make_controller("tdpa")
    a = pc.step(*GOOD[:2], GOOD[3])
    kept = a.copy()
    b = pc.step(np.array([3.0, 3.0, 3.0]), np.array([-1.0, 0.0, 0.0]), GOOD[3])
    assert a is b
    assert not np.array_equal(kept.f_cmd, b.f_cmd)


@pytest.mark.parametrize("n", [1, 2, 4, 7])
def test_step_works_in_any_dimension(n):
    rng = np.random.default_rng(n)
    for name in BUILTIN:
        pc = make_controller(name)
        for _ in range(5):
            r = pc.step(rng.normal(size=n), rng.normal(size=n), np.full(n, 3.0))
            assert r.f_cmd.shape == (n,)


@pytest.mark.parametrize("name", BUILTIN)
def test_controllers_pickle_round_trip_mid_episode(name):
    import pickle

    rng = np.random.default_rng(7)
    pc = make_controller(name)
    for _ in range(20):
        pc.step(rng.normal(size=3), rng.normal(size=3), np.full(3, 2.0))
    twin = pickle.loads(pickle.dumps(pc))
    for _ in range(20):
        f, v = rng.normal(size=3), rng.normal(size=3)
        a = pc.step(f, v, np.full(3, 2.0))
        b = twin.step(f, v, np.full(3, 2.0))
        np.testing.assert_array_equal(a.f_cmd, b.f_cmd)
        assert a.energy == b.energy


@pytest.mark.parametrize("name", BUILTIN)
def test_step_after_another_dimension_returns_the_right_length(name):
    """One controller stepped with n = 6, then n = 3: the reused result must be rebuilt."""
    pc = make_controller(name)
    pc.step(np.ones(6), np.ones(6), np.full(6, 3.0))
    r = pc.step(np.array([1.0, 2.0, 3.0]), np.array([0.1, 0.0, 0.0]), np.full(3, 5.0))
    assert r.f_cmd.shape == (3,)
    again = pc.step(np.array([1.0, 2.0, 3.0]), np.array([0.1, 0.0, 0.0]), np.full(3, 5.0))
    assert again.f_cmd.shape == (3,)
