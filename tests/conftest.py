import os

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest
from hypothesis import HealthCheck, settings

# CI replays a fixed, larger sample (a landing must not depend on a lucky draw); developers'
# runs draw new examples every time, which is where new edge cases get found.
settings.register_profile(
    "ci",
    max_examples=200,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile("dev", max_examples=100, deadline=None)
settings.load_profile("ci" if os.environ.get("CI") else "dev")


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
