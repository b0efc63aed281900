"""Ray backend: a study's episodes as Ray tasks (``pip install haptic-gym[ray]``).

Each episode is one task of :func:`haptic_gym.harness.episode.run_one` (one CPU each), so a
record is the same, number for number, as with the local backend; the driver still writes the
results file, so resume works the same. With ``address=None`` a local Ray instance is started
(and stopped afterwards); with an address (``"ray://head:10001"``, ``"auto"``) the tasks go to
that cluster, whose nodes must have haptic_gym (and any plug-in controller) installed.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from typing import Any

from haptic_gym.harness.episode import EpisodeFn, crash_record, run_one


def check_ray(address: str | None) -> None:
    """Refuse a Ray run that cannot start, before any work: Ray missing, or an address that
    does not accept a connection within
    :data:`~haptic_gym.validation.RAY_CONNECT_TIMEOUT_S` (10 s).

    Raises:
        ConfigError: naming the extra to install or the unreachable address.
    """
    from haptic_gym.validation import probe_address, require_extra

    require_extra("ray", "the Ray backend (--backend ray)")
    if address is not None:
        probe_address(address)


def iter_ray(
    episodes: Sequence[Mapping[str, Any]],
    episode_fn: str | EpisodeFn | None = None,
    address: str | None = None,
    num_cpus: int | None = None,
) -> Iterator[dict[str, Any]]:
    """Run episodes as Ray tasks and yield their records as they finish.

    Args:
        episodes: :meth:`~haptic_gym.harness.episode.Episode.to_dict` forms.
        episode_fn: See :func:`~haptic_gym.harness.episode.resolve_episode_fn`.
        address: Ray cluster address; ``None`` starts a local instance.
        num_cpus: CPUs of a local instance (``None``: all); ignored with an address.

    Raises:
        RuntimeError: if Ray is not installed.
    """
    try:
        import ray
    except ImportError as exc:
        raise RuntimeError(
            "the Ray backend needs Ray: pip install 'haptic-gym[ray]' (or pip install ray)"
        ) from exc
    if not episodes:
        return
    started = False
    if not ray.is_initialized():
        kw: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
        if address is None:
            kw["num_cpus"] = num_cpus
        ray.init(address=address, **kw)
        started = True
    try:
        task = ray.remote(num_cpus=1, max_retries=1)(run_one)
        refs = {task.remote(dict(ep), episode_fn): ep for ep in episodes}
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                try:
                    yield ray.get(ref)
                except Exception as exc:  # worker died or task lost: try again next run
                    yield crash_record(refs[ref], f"ray task failed: {type(exc).__name__}: {exc}")
    finally:
        if started:
            ray.shutdown()
