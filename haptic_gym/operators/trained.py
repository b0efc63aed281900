"""Trained operators: SB3 policies behind the :class:`~haptic_gym.operators.base.Operator` protocol.

Shipped agents (``haptic_gym.agent_zoo``, the repository's ``agents/``) are stored in this
project's own *safe format*, two files per agent:

* ``<name>.json``, the model card: algorithm, network shape, observation scaling, the env it
  was trained in (PC, reward mode, device), timesteps, seed, library versions, its scores and
  the SHA-256 of the weights;
* ``<name>.pth``, the policy's ``state_dict``, read with ``torch.load(..., weights_only=True)``
  (tensors only, no pickle of arbitrary objects) into an SB3 policy rebuilt from the card.

A stable-baselines3 ``.zip`` (what ``model.save`` writes) unpickles Python objects on load,
which can run arbitrary code. :func:`load_operator` refuses such a file with an
:class:`UnsafeCheckpointWarning` unless the caller passes ``trust=True`` (CLI:
``--trust-checkpoint``); :func:`export_agent` converts a model to the safe format.

Example:
    >>> from haptic_gym.operators.trained import list_agents, load_agent
    >>> op = load_agent(list_agents()[0])  # doctest: +SKIP
    >>> action, _ = op.predict(obs)  # doctest: +SKIP
"""

from __future__ import annotations

import hashlib
import json
import pickle
import re
import warnings
import zipfile
from collections.abc import Mapping, Sequence
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from haptic_gym.validation import (
    ConfigError,
    check_choice,
    check_float,
    check_int,
    check_name,
    check_vector,
    require_extra,
)

__all__ = [
    "CARD_FORMAT",
    "OBS_CENTER",
    "OBS_SCALE",
    "TrainedOperator",
    "UnsafeCheckpointError",
    "UnsafeCheckpointWarning",
    "agent_card",
    "check_card",
    "export_agent",
    "list_agents",
    "load_agent",
    "load_operator",
    "scale_observation",
    "shipped_card",
    "shipped_card_path",
]

#: ``format`` field of a model card written by :func:`export_agent`.
CARD_FORMAT = "haptic-gym-agent/1"
#: Observation centre the policies see (obs − centre) / scale: home (0, 0, −0.15) m for the
#: handle and target positions, 0 for velocities (m/s), forces (N) and the contact flag.
OBS_CENTER: tuple[float, ...] = (
    0.0,
    0.0,
    -0.15,
    0.0,
    0.0,
    0.0,
    0.0,
    0.0,
    0.0,
    0.0,
    0.0,
    -0.15,
    0.0,
)
#: Observation scale: 0.05 m positions, 0.5 m/s velocities, 20 N forces, contact flag 1.
OBS_SCALE: tuple[float, ...] = (0.05,) * 3 + (0.5,) * 3 + (20.0,) * 3 + (0.05,) * 3 + (1.0,)

_ACTIVATIONS = ("tanh", "relu")


class UnsafeCheckpointWarning(UserWarning):
    """Loading this checkpoint unpickles Python objects, which can run arbitrary code."""


class UnsafeCheckpointError(PermissionError):
    """An unpickling checkpoint was not loaded because the caller did not opt in."""


def scale_observation(
    obs: np.ndarray,
    center: Sequence[float] = OBS_CENTER,
    scale: Sequence[float] = OBS_SCALE,
) -> np.ndarray:
    """The policy's view of a ``HapticWall-v0`` observation: ``(obs - center) / scale``.

    Args:
        obs: Observation(s), shape ``(13,)`` or ``(n, 13)`` (units of the env's table).
        center: Per-entry centre (same units).
        scale: Per-entry scale (same units), > 0.

    Returns:
        Dimensionless float32 array of the same shape.
    """
    o = np.asarray(obs, dtype=np.float64)
    return ((o - np.asarray(center)) / np.asarray(scale)).astype(np.float32)


def _spaces(card: Mapping[str, Any]):
    from gymnasium import spaces

    n = len(card["observation"]["center"])
    obs_space = spaces.Box(-np.inf, np.inf, shape=(n,), dtype=np.float32)
    act_space = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
    return obs_space, act_space


def _activation(name: str):
    import torch.nn as nn

    if name not in _ACTIVATIONS:
        raise ValueError(f"unknown activation {name!r}; known: {', '.join(_ACTIVATIONS)}")
    return nn.Tanh if name == "tanh" else nn.ReLU


def build_policy(card: Mapping[str, Any]):
    """An untrained SB3 policy with the architecture the card describes.

    Args:
        card: Model card (``algo`` ``"ppo"`` or ``"sac"``, ``policy.net_arch``,
            ``policy.activation``, ``policy.log_std_init``).

    Raises:
        ValueError: for an unknown algorithm or activation.
    """
    algo = card.get("algo")
    pol = card.get("policy", {})
    obs_space, act_space = _spaces(card)
    net_arch = [int(v) for v in pol.get("net_arch", [64, 64])]
    act = _activation(str(pol.get("activation", "tanh")))

    def lr(_progress: float) -> float:
        return 0.0

    if algo == "ppo":
        from stable_baselines3.common.policies import ActorCriticPolicy

        return ActorCriticPolicy(
            obs_space,
            act_space,
            lr,
            net_arch={"pi": net_arch, "vf": net_arch},
            activation_fn=act,
            log_std_init=float(pol.get("log_std_init", 0.0)),
        )
    if algo == "sac":
        from stable_baselines3.sac.policies import SACPolicy

        return SACPolicy(obs_space, act_space, lr, net_arch=net_arch, activation_fn=act)
    raise ValueError(f"unknown algo {algo!r}; known: ppo, sac")


class TrainedOperator:
    """An SB3 policy as an :class:`~haptic_gym.operators.base.Operator`.

    The policy sees :func:`scale_observation` of the env's observation and returns the
    hand-target velocity in units of the env's ``max_target_speed`` (the action box
    ``[-1, 1]³`` bounds the hand speed). Deterministic actions are the policy's mean action.

    Args:
        policy: An SB3 ``BasePolicy`` (``ActorCriticPolicy`` or ``SACPolicy``).
        center: Observation centre (see :data:`OBS_CENTER`).
        scale: Observation scale (see :data:`OBS_SCALE`).
        name: Agent name.
        card: The model card (kept for reference; ``{}`` if none).
        num_threads: ``torch.set_num_threads`` at construction (1 is fastest for a small MLP
            on one observation and keeps parallel leaderboard workers from oversubscribing);
            ``None`` leaves torch's setting alone.
    """

    def __init__(
        self,
        policy: Any,
        center: Sequence[float] = OBS_CENTER,
        scale: Sequence[float] = OBS_SCALE,
        name: str = "",
        card: Mapping[str, Any] | None = None,
        num_threads: int | None = 1,
    ) -> None:
        import torch

        if num_threads is not None:
            torch.set_num_threads(int(num_threads))
        self.policy = policy
        self.policy.set_training_mode(False)
        self.center = np.asarray(center, dtype=np.float64)
        self.scale = np.asarray(scale, dtype=np.float64)
        if self.center.shape != self.scale.shape or np.any(self.scale <= 0):
            raise ValueError("center and scale must have the same shape and scale must be > 0")
        self.name = name
        self.card: dict[str, Any] = dict(card or {})

    def reset(self, rng: np.random.Generator) -> None:
        """Start an episode. The policy has no memory; a stochastic ``predict`` samples from
        torch's global generator, which is seeded here from ``rng`` so that the episode's
        randomness still comes from ``rng`` alone."""
        import torch

        torch.manual_seed(int(rng.integers(0, 2**63 - 1)))

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """The action for one observation (shape ``(3,)``) or a batch (``(n, 3)``), float32."""
        obs = np.asarray(observation, dtype=np.float64)
        if obs.shape[-1:] != self.center.shape:
            raise ValueError(
                f"expected observations with {self.center.shape[0]} entries, got {obs.shape}"
            )
        action, _ = self.policy.predict(
            scale_observation(obs, self.center, self.scale), deterministic=deterministic
        )
        return np.asarray(action, dtype=np.float32), state


# ---------------------------------------------------------------------- safe format
def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def versions() -> dict[str, str]:
    """Versions of the libraries a card records (python, torch, SB3, gymnasium, numpy,
    mujoco, haptic_gym): the short form; the card's ``environment`` has the full record."""
    import platform

    import haptic_gym
    from haptic_gym.provenance import package_version

    keys = {"torch": "torch", "stable_baselines3": "stable-baselines3", "gymnasium": "gymnasium",
            "numpy": "numpy", "mujoco": "mujoco"}  # fmt: skip
    out = {"python": platform.python_version()}
    for key, dist in keys.items():
        out[key] = package_version(dist) or "missing"
    out["haptic_gym"] = str(haptic_gym.__version__)
    return out


def export_agent(
    model: Any,
    out_dir: str | Path,
    name: str,
    card: Mapping[str, Any] | None = None,
) -> Path:
    """Write a trained SB3 model in the safe format: ``<name>.json`` + ``<name>.pth``.

    Args:
        model: A trained ``PPO`` or ``SAC`` model (or anything with ``.policy``), trained on
            :func:`scale_observation`-scaled observations.
        out_dir: Directory to write to (created).
        name: Agent name (file stem); letters, digits, ``-`` and ``_``.
        card: Extra card fields (env, training, scores, ...); ``algo`` and ``policy`` are
            taken from the model unless given, ``versions`` and ``environment``
            (:func:`haptic_gym.provenance.environment`, without physics) from this process.

    Returns:
        Path of the card (``<name>.json``).
    """
    import torch

    check_name("agent name", name)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    policy = model.policy
    c: dict[str, Any] = dict(card or {})
    if "algo" not in c:
        c["algo"] = type(model).__name__.lower()
    if "policy" not in c:
        c["policy"] = policy_spec(policy)
    c.setdefault("observation", {"center": list(OBS_CENTER), "scale": list(OBS_SCALE)})
    c.setdefault("versions", versions())
    if "environment" not in c:
        from haptic_gym.provenance import environment

        c["environment"] = environment()
    c["format"] = CARD_FORMAT
    c["name"] = name
    weights = out / f"{name}.pth"
    state = {k: v.detach().cpu().clone() for k, v in policy.state_dict().items()}
    torch.save(state, weights)
    c["weights"] = weights.name
    c["weights_sha256"] = _sha256(weights)
    c["weights_bytes"] = weights.stat().st_size
    path = out / f"{name}.json"
    path.write_text(json.dumps(c, indent=2) + "\n", encoding="utf-8")
    return path


def policy_spec(policy: Any) -> dict[str, Any]:
    """The card's ``policy`` entry of an SB3 policy: ``net_arch`` (hidden sizes),
    ``activation`` and, for PPO, ``log_std_init``."""
    import torch.nn as nn

    arch = policy.net_arch
    if isinstance(arch, dict):
        pi, vf = list(arch.get("pi", [])), list(arch.get("vf", []))
        if pi != vf:
            raise ValueError(f"the safe format needs equal pi and vf sizes, got {arch}")
        arch = pi
    act_fn = getattr(policy, "activation_fn", None) or policy.net_args["activation_fn"]
    if act_fn is nn.Tanh:
        act = "tanh"
    elif act_fn is nn.ReLU:
        act = "relu"
    else:
        raise ValueError(f"the safe format supports tanh and relu activations, got {act_fn}")
    spec: dict[str, Any] = {"net_arch": [int(v) for v in arch], "activation": act}
    if hasattr(policy, "log_std_init"):
        spec["log_std_init"] = float(policy.log_std_init)
    return spec


def agent_card(path: str | Path) -> dict[str, Any]:
    """Read and check a model card (:func:`check_card`).

    Raises:
        ValueError: if the file is not a card of :data:`CARD_FORMAT` (a zip archive renamed
            ``.json``, bytes that are not UTF-8 JSON, or JSON of another format), or a field
            is unusable, one line.
        OSError: if the file cannot be read.
    """
    card = _read_card(path)
    check_card(card, str(path))
    return card


#: Largest hidden layer a card may ask for, and most hidden layers.
MAX_LAYER_WIDTH = 4096
MAX_LAYERS = 16


def check_card(card: Mapping[str, Any], source: str = "card") -> None:
    """Check the fields of a model card that loading reads, before anything is built.

    ``algo`` (``ppo``/``sac``), ``policy`` (an object: ``net_arch`` a list of at most
    :data:`MAX_LAYERS` widths in 1..:data:`MAX_LAYER_WIDTH`, ``activation`` one of tanh, relu,
    ``log_std_init`` a finite number), ``observation`` (an object: ``center`` and ``scale``
    :data:`~haptic_gym.envs.observation.OBS_SIZE` finite numbers each, scales > 0, and a
    ``dim`` if given equal to that size), ``weights`` (a file name beside the card) and ``env``
    (an object; ``episode_seconds`` and ``operator_rate`` positive numbers, ``device`` a
    name).

    Raises:
        ConfigError: one line naming the card, the field, the bad value and what was expected.
    """
    from haptic_gym.envs.observation import OBS_SIZE

    def field(name: str, fn, *a, **k):
        try:
            return fn(name, *a, **k)
        except ConfigError as exc:
            raise ConfigError(f"{source}: {exc}") from None

    def obj(name: str, value: Any) -> Mapping[str, Any]:
        if not isinstance(value, Mapping):
            raise ConfigError(f"{source}: {name} must be an object, got {_show(value)}")
        return value

    field("algo", check_choice, card.get("algo"), ("ppo", "sac"))
    pol = obj("policy", card.get("policy", {}))
    arch = pol.get("net_arch", [64, 64])
    if not isinstance(arch, list) or len(arch) > MAX_LAYERS:
        raise ConfigError(
            f"{source}: policy.net_arch must be a list of at most {MAX_LAYERS} layer widths, "
            f"got {_show(arch)}"
        )
    for i, w in enumerate(arch):
        field(f"policy.net_arch[{i}]", check_int, w, lo=1, hi=MAX_LAYER_WIDTH)
    field("policy.activation", check_choice, pol.get("activation", "tanh"), _ACTIVATIONS)
    if "log_std_init" in pol:
        field("policy.log_std_init", check_float, pol["log_std_init"], lo=-20.0, hi=20.0)
    obs = obj("observation", card.get("observation"))
    if "dim" in obs and (
        isinstance(obs["dim"], bool) or not isinstance(obs["dim"], int) or obs["dim"] != OBS_SIZE
    ):
        raise ConfigError(
            f"{source}: observation.dim must be {OBS_SIZE} (the entries of a HapticWall-v0 "
            f"observation), got {_show(obs['dim'])}"
        )
    for key in ("center", "scale"):
        if key not in obs:
            raise ConfigError(
                f"{source}: observation.{key} is missing: expected {OBS_SIZE} numbers "
                f"(the {OBS_SIZE} entries of a HapticWall-v0 observation)"
            )
        v = field(f"observation.{key}", check_vector, obs[key], OBS_SIZE)
        if key == "scale" and not (v > 0).all():
            raise ConfigError(
                f"{source}: observation.scale must be {OBS_SIZE} numbers > 0, got {_show(obs[key])}"
            )
    weights = card.get("weights")
    if weights is not None and (
        not isinstance(weights, str) or not weights or Path(weights).name != weights
    ):
        raise ConfigError(
            f"{source}: weights must be a file name beside the card, got {_show(weights)}"
        )
    env = obj("env", card.get("env", {}))
    if "episode_seconds" in env:
        field("env.episode_seconds", check_float, env["episode_seconds"], lo=0.0, lo_open=True)
    if "operator_rate" in env:
        field("env.operator_rate", check_float, env["operator_rate"], lo=0.0, lo_open=True)
    if "device" in env and not isinstance(env["device"], str):
        raise ConfigError(
            f"{source}: env.device must be a device setting name, got {env['device']!r}"
        )


def _show(value: Any) -> str:
    s = repr(value).replace("\n", " ")
    return s if len(s) <= 80 else s[:77] + "..."


def _read_card(path: str | Path) -> dict[str, Any]:
    """A card's JSON, checked to be of :data:`CARD_FORMAT` only (fields unchecked)."""
    p = Path(path)
    raw = p.read_bytes()
    if raw[:4] == b"PK\x03\x04":
        raise ConfigError(
            f"{p}: refused: this is a zip archive (an SB3 model?), not a JSON model card; "
            "nothing in it was read"
        )
    try:
        card = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError(f"{p}: not a haptic-gym agent card (not UTF-8 JSON: {exc})") from None
    if not isinstance(card, dict) or card.get("format") != CARD_FORMAT:
        raise ConfigError(f"{p}: not a haptic-gym agent card (format {CARD_FORMAT!r})")
    return card


def _refusal_reason(exc: BaseException) -> str:
    """What torch's ``weights_only`` loader objected to, without its advice to turn it off."""
    text = str(exc)
    m = re.search(r"[Uu]nsupported (?:GLOBAL|global|operand)[^\n]*", text)
    if m:
        return m.group(0).strip().rstrip(".")
    lines = [
        ln.strip()
        for ln in text.splitlines()
        if ln.strip() and "weights_only" not in ln and "documentation" not in ln
    ]
    return lines[0].rstrip(".") if lines else type(exc).__name__


def _load_weights(weights: Path) -> Any:
    """``torch.load(weights_only=True)``; a refusal becomes one line saying what and why.

    Raises:
        UnsafeCheckpointError: if the file holds anything but tensors (nothing was run).
        ValueError: if the file is not a torch file at all.
    """
    import torch

    try:
        return torch.load(weights, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        raise UnsafeCheckpointError(
            f"{weights}: the weights hold Python objects, not only tensors "
            f"({_refusal_reason(exc)}); not loaded, nothing in the file was run. Use only "
            "weights written by export_agent"
        ) from None
    except (RuntimeError, EOFError, OSError, ValueError) as exc:
        raise ConfigError(
            f"{weights}: not a torch state-dict file ({_refusal_reason(exc)})"
        ) from None


def _load_safe(card_path: Path, num_threads: int | None) -> TrainedOperator:
    card = agent_card(card_path)  # a bad field is named first, with or without the extra
    require_extra("rl", "loading a trained agent")
    weights = card_path.with_name(card.get("weights", card_path.stem + ".pth"))
    if not weights.is_file():
        raise FileNotFoundError(f"{card_path}: weights file {weights.name} is missing")
    digest = card.get("weights_sha256")
    if digest is not None and _sha256(weights) != digest:
        raise ValueError(f"{weights}: SHA-256 does not match the card (corrupted or replaced)")
    state = _load_weights(weights)
    policy = build_policy(card)
    policy.load_state_dict(state)
    obs = card["observation"]
    return TrainedOperator(
        policy, obs["center"], obs["scale"], card.get("name", card_path.stem), card, num_threads
    )


def _zip_algo(path: Path) -> str:
    """``"ppo"`` or ``"sac"`` from an SB3 zip's ``data`` JSON, read without unpickling."""
    try:
        with zipfile.ZipFile(path) as zf:
            data = json.loads(zf.read("data"))
    except (zipfile.BadZipFile, KeyError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError(f"{path}: not a stable-baselines3 zip ({exc})") from None
    if not isinstance(data, dict) or not isinstance(data.get("policy_class", {}), dict):
        raise ConfigError(f"{path}: not a stable-baselines3 zip (no policy_class entry)")
    module = str(data.get("policy_class", {}).get("__module__", ""))
    if module.startswith("stable_baselines3.sac"):
        return "sac"
    if module.startswith("stable_baselines3.common.policies"):
        return "ppo"
    raise ValueError(f"{path}: cannot tell the algorithm of this SB3 zip ({module!r})")


def load_operator(
    path: str | Path,
    trust: bool = False,
    algo: str | None = None,
    num_threads: int | None = 1,
) -> TrainedOperator:
    """Load a trained operator from a model card (safe) or an SB3 ``.zip`` (unpickles).

    Args:
        path: ``<name>.json`` card (with ``<name>.pth`` next to it), or an SB3 ``.zip``.
        trust: Opt in to unpickling a ``.zip``; only for files from a source you trust.
        algo: ``"ppo"`` or ``"sac"`` for a ``.zip`` (default: read from the zip's metadata).
        num_threads: See :class:`TrainedOperator`.

    Returns:
        The operator. A ``.zip`` is assumed to have been trained on
        :func:`scale_observation` with the default centre and scale (what
        ``haptic-gym train-operator`` does).

    Raises:
        UnsafeCheckpointError: for a ``.zip`` without ``trust=True`` (after an
            :class:`UnsafeCheckpointWarning`): nothing was unpickled.
        ValueError, FileNotFoundError: for a bad card or missing weights; ``ConfigError``
            naming the ``rl`` extra when torch or stable-baselines3 is missing.
    """
    p = Path(path)
    if p.suffix == ".zip":
        if not trust:
            msg = (
                f"{p} is a stable-baselines3 zip: loading it unpickles Python objects, which "
                "can run arbitrary code. Pass trust=True (CLI: --trust-checkpoint) only if you "
                "trust its source, or convert it once with "
                "haptic_gym.operators.trained.export_agent to the safe card + .pth format."
            )
            warnings.warn(msg, UnsafeCheckpointWarning, stacklevel=2)
            raise UnsafeCheckpointError(msg)
        require_extra("rl", "loading an SB3 zip")
        kind = algo or _zip_algo(p)
        if kind == "ppo":
            from stable_baselines3 import PPO as Algo
        elif kind == "sac":
            from stable_baselines3 import SAC as Algo
        else:
            raise ValueError(f"unknown algo {kind!r}; known: ppo, sac")
        model = Algo.load(p, device="cpu")
        return TrainedOperator(model.policy, name=p.stem, num_threads=num_threads)
    if p.is_dir():
        cards = sorted(p.glob("*.json"))
        cards = [c for c in cards if _is_card(c)]
        if len(cards) != 1:
            raise ValueError(f"{p}: expected exactly one agent card, found {len(cards)}")
        p = cards[0]
    return _load_safe(p, num_threads)


def _is_card(path: Path) -> bool:
    """A card of our format (a card with a bad field is still one: loading it says which)."""
    try:
        _read_card(path)
    except (ValueError, OSError):
        return False
    return True


# ---------------------------------------------------------------------- shipped agents
def _zoo() -> Path:
    return Path(str(resources.files("haptic_gym.agent_zoo")))


def list_agents() -> list[str]:
    """Names of the shipped agents (cards in ``haptic_gym.agent_zoo``), sorted."""
    try:
        zoo = _zoo()
    except ModuleNotFoundError:  # pragma: no cover - the package is always installed with us
        return []
    return sorted(p.stem for p in zoo.glob("*.json") if _is_card(p))


def shipped_card_path(name: str) -> Path:
    """The path of a shipped agent's card (checked as :func:`shipped_card` checks it)."""
    shipped_card(name)
    return _zoo() / f"{name}.json"


def shipped_card(name: str) -> dict[str, Any]:
    """The model card of a shipped agent.

    Raises:
        ValueError: for an unknown name (the message lists the shipped ones) or one that is
            not a plain name (``../x``: names never leave the agent folder).
    """
    try:
        check_name("agent name", name)
    except ConfigError as exc:
        raise ConfigError(f"{exc}; shipped agents: {', '.join(list_agents())}") from None
    path = _zoo() / f"{name}.json"
    if not path.is_file():
        raise ValueError(f"unknown agent {name!r}; shipped agents: {', '.join(list_agents())}")
    return agent_card(path)


def load_agent(name: str, num_threads: int | None = 1) -> TrainedOperator:
    """A shipped agent by name, through the safe path (card + ``weights_only`` state dict).

    Raises:
        ValueError: for an unknown name (the message lists the shipped ones).
    """
    shipped_card(name)
    return _load_safe(_zoo() / f"{name}.json", num_threads)
