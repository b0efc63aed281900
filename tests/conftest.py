import os

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest
from hypothesis import HealthCheck, settings

# Hypothesis profiles (docs/controllers.md, "Hypothesis profiles"). Every run, CI's and a
# developer's (`./dev.sh test`), replays the same derandomized sample by default: a landing
# must not depend on a lucky draw nor on the machine. HYPOTHESIS_PROFILE=explore draws new
# examples (more of them, each run different): that is where new edge cases get found, and a
# case found there is kept as an @example on its test so that every run replays it.
PROFILES = {
    "ci": "the default: a fixed sample, the same on every run and machine",
    "explore": "500 new random examples per test on every run, to hunt for edge cases",
    "dev": "100 new random examples per test on every run, a quicker exploration",
}
settings.register_profile(
    "ci",
    max_examples=200,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile(
    "explore",
    max_examples=500,
    deadline=None,
    derandomize=False,
    print_blob=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile("dev", max_examples=100, deadline=None)


def _no_local_constants(config: pytest.Config) -> None:
    """Keep hypothesis from drawing the literals of the project's own modules (ci profile).

    Hypothesis (6.131 on) also draws, now and then, numbers it finds in the source of the
    non-test modules imported so far (haptic_gym's). Which those are depends on the test files
    that ran before in the same process, so a derandomized test drew other examples alone than
    after tests/test_goldens.py, say. Without them, the ci sample depends only on the test's code
    and hypothesis's version. This replaces a private function (hypothesis is pinned in
    requirements/lock.txt); if a new version lacks it, pytest warns.
    """
    try:
        from hypothesis.internal.conjecture import providers

        empty = providers.Constants()
        if not callable(providers._get_local_constants):
            raise AttributeError("_get_local_constants")
    except (ImportError, AttributeError) as exc:
        config.issue_config_time_warning(
            pytest.PytestConfigWarning(
                f"tests/conftest.py: cannot turn off hypothesis's local constants ({exc!r}): "
                "derandomized examples may depend on which test files run together"
            ),
            stacklevel=2,
        )
        return
    providers._get_local_constants = lambda: empty


@pytest.hookimpl(tryfirst=True)  # before hypothesis's plugin: --hypothesis-profile still wins
def pytest_configure(config: pytest.Config) -> None:
    name = os.environ.get("HYPOTHESIS_PROFILE", "").strip() or "ci"
    if name not in PROFILES:
        known = "; ".join(f"{k}: {v}" for k, v in PROFILES.items())
        raise pytest.UsageError(
            f"HYPOTHESIS_PROFILE={name!r} is not one of this project's hypothesis profiles "
            f"(tests/conftest.py). Known: {known}"
        )
    settings.load_profile(name)
    if (config.getoption("--hypothesis-profile", None) or name) == "ci":
        _no_local_constants(config)


@pytest.fixture(scope="session")
def build_backend() -> None:
    """Skip unless setuptools >= 68 (pyproject.toml's build-system) is installed: the tests that
    build a wheel or install a package do it with --no-build-isolation, so nothing is fetched."""
    from importlib import metadata

    try:
        major = int(metadata.version("setuptools").split(".")[0])
    except (metadata.PackageNotFoundError, ValueError):
        major = 0
    if major < 68:
        pytest.skip("setuptools>=68 not installed (the build backend; in the dev extra's lock)")
