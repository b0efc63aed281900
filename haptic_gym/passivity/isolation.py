"""Plug-in PCs behind a process boundary: a plug-in runs in a child process of its own.

A benchmark scores other people's code, so a plug-in PC (any controller that is not one of
:data:`haptic_gym.passivity.BUILTIN`) runs in a process of its own and sees exactly what a PC
sees on a real device each tick: the reference force, the velocity, the displacement, the
force held, the per-axis limits, the port geometry and its sample period. It cannot reach the
simulator, the loop, other PCs or the results store of the process that scores it; what it
prints goes to a log file, never to the scorer's stdout.

:class:`IsolatedController` is the scorer's side: it has the interface the loop drives
(``step``, ``reset``, ``set_geometry``, ``energy``, ``uses_geometry``, ``ts``, ``name``) and
forwards each call to the child over two pipes, a fixed-size binary message each way. The child
(:mod:`haptic_gym.passivity._isolated_child`) builds the PC with
:func:`~haptic_gym.passivity.make_controller` and answers. Every call has a deadline and every
episode a wall-clock limit (:class:`IsolationSettings`); a child that exits, crashes, hangs,
calls ``sys.exit`` or answers garbage raises :class:`PluginFailure`, which the loop lets through
and the harness turns into a failed episode with a one-line reason. A plug-in whose ``step``
raises an ordinary exception is what it is in-process: a divergence blamed on the PC.

Children are kept per ``(spec, ts, observer)`` in the process that drives them and reused from
one episode to the next (their PC is reset at every episode); one that failed is killed and a
new one is started at the next episode.

Example:
    >>> from haptic_gym.passivity.isolation import IsolatedController
    >>> pc = IsolatedController("tdpa")  # doctest: +SKIP
    >>> pc.reset(); res = pc.step(f, v, fmax)  # doctest: +SKIP
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import select
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator, Mapping
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np

from haptic_gym.passivity.base import KEEP
from haptic_gym.passivity.result import Dissipation
from haptic_gym.validation import ConfigError

#: Isolation modes: a plug-in in a child process, or in the scoring process (trusted code).
MODES = ("process", "in-process")

# ---------------------------------------------------------------- the wire format (float64)
#: Request: ``[op, f_ref(3), v(3), f_max(3), dx(3), f_held(3), dx?, f_held?, pull op,
#: pull(3), inertia op, inertia(9)]``.
REQ_SIZE = 32
#: Response: ``[status, f_cmd(3), energy, dissipated, alpha, alpha_o, pc.energy]``; a status
#: that carries text has its byte count in slot 1 and the UTF-8 text follows.
RESP_SIZE = 9
OP_STEP, OP_RESET, OP_QUIT = 1.0, 2.0, 3.0
R_DX, R_HELD, R_PULL_OP, R_PULL, R_INERTIA_OP, R_INERTIA = 16, 17, 18, 19, 22, 23
#: Pull op: 0 no change, 1 ``None``, 2 the vector in ``R_PULL``.
#: Inertia op: 0 keep, 1 ``None``, 2 a scalar in ``R_INERTIA``, 3 a 3x3 matrix (row-major).
ST_OK, ST_RAISED, ST_EXIT, ST_HELLO, ST_BAD, ST_BAD_CMD = 0.0, 1.0, 2.0, 3.0, 4.0, 5.0
#: The longest text a child may send (bytes); longer is a protocol violation.
MAX_TEXT = 65536


class PluginFailure(Exception):
    """A plug-in PC's process failed: it exited, crashed, hung, overran the episode's
    wall-clock limit, called ``sys.exit`` or broke the protocol. The message is one line.

    The loop does not treat it as the PC's divergence: it ends the episode, and the harness
    records a failed episode with this message."""


@dataclass(frozen=True)
class IsolationSettings:
    """How plug-in PCs run.

    Attributes:
        mode: ``"process"`` (a child process per plug-in; the harness's default) or
            ``"in-process"`` (trusted code, in the scoring process; its records say so).
        call_timeout: Deadline of one ``step`` or ``reset`` (s), generous for a loaded
            host; a real device at 5 kHz allows 0.2 ms.
        episode_timeout: Wall-clock limit of one episode from its ``reset`` (s).
        startup_timeout: Deadline for a child to import the plug-in and build its PC (s).
        log_dir: Folder for the children's stdout and stderr (``plugin-<name>.log``);
            ``None``: the system's temporary folder.
    """

    mode: str = "process"
    call_timeout: float = 2.0
    episode_timeout: float = 600.0
    startup_timeout: float = 120.0
    log_dir: str | None = None

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ConfigError(f"plug-in isolation mode {self.mode!r} is not one of {MODES}")
        for field in ("call_timeout", "episode_timeout", "startup_timeout"):
            x = getattr(self, field)
            if (
                isinstance(x, bool)
                or not isinstance(x, (int, float))
                or not (math.isfinite(x) and x > 0)
            ):
                raise ConfigError(
                    f"plug-in {field} must be a finite number of seconds > 0, got {x!r}"
                )

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form (what an episode carries to its worker)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any] | None) -> IsolationSettings:
        """Inverse of :meth:`to_dict`; ``None`` or ``{}`` gives the defaults.

        Raises:
            ConfigError: for an unknown field or a bad value, naming it.
        """
        d = dict(d or {})
        known = set(cls.__dataclass_fields__)
        bad = sorted(set(d) - known)
        if bad:
            raise ConfigError(f"unknown plug-in isolation setting(s) {bad}; known: {sorted(known)}")
        return cls(**d)


_settings = IsolationSettings(mode="in-process")


def current() -> IsolationSettings:
    """The settings in force in this process (library default: ``in-process``; the harness
    sets ``process`` around each episode unless told otherwise)."""
    return _settings


@contextlib.contextmanager
def using(settings: IsolationSettings | Mapping[str, Any] | None) -> Iterator[IsolationSettings]:
    """Apply ``settings`` (an instance or its dict) within a ``with`` block."""
    global _settings
    s = (
        settings
        if isinstance(settings, IsolationSettings)
        else IsolationSettings.from_dict(settings)
    )
    old, _settings = _settings, s
    try:
        yield s
    finally:
        _settings = old


def is_builtin(spec: object) -> bool:
    """Whether ``spec`` names a built-in PC (these always run in-process, compiled)."""
    from haptic_gym.passivity import BUILTIN

    return isinstance(spec, str) and spec in BUILTIN


def isolates(spec: object) -> bool:
    """Whether a PC given as ``spec`` runs behind the process boundary under :func:`current`."""
    return isinstance(spec, str) and not is_builtin(spec) and _settings.mode == "process"


# ---------------------------------------------------------------------------- the child
class _Child:
    """One child process holding one plug-in PC, and the scorer's ends of its two pipes."""

    def __init__(self, spec: str, ts: float, observer: str, settings: IsolationSettings) -> None:
        self.spec = spec
        self.settings = settings
        self.log_path = _log_path(spec, settings.log_dir)
        try:
            self.log_start = os.path.getsize(self.log_path)
        except OSError:
            self.log_start = 0
        r_req, w_req = os.pipe()
        r_resp, w_resp = os.pipe()
        code = "from haptic_gym.passivity._isolated_child import main; main()"
        env = dict(os.environ)  # the plug-in imports as it would here: this process's path
        env["PYTHONPATH"] = os.pathsep.join(os.path.abspath(p or ".") for p in sys.path)
        with open(self.log_path, "ab") as log:
            try:
                self.proc = subprocess.Popen(
                    [sys.executable, "-c", code, str(r_req), str(w_resp), spec, repr(ts), observer],
                    pass_fds=(r_req, w_resp),
                    stdin=subprocess.DEVNULL,
                    stdout=log,
                    stderr=log,
                    close_fds=True,
                    start_new_session=True,
                    env=env,
                )
            finally:
                os.close(r_req)
                os.close(w_resp)
        self.w, self.r = w_req, r_resp
        self.poll = select.poll()
        self.poll.register(self.r, select.POLLIN | select.POLLHUP | select.POLLERR)
        self.resp = np.zeros(RESP_SIZE)
        self.resp_bytes = memoryview(self.resp).cast("B")
        self.dead = ""
        hello = self.receive(settings.startup_timeout, "starting")
        if hello != ST_HELLO:
            self.fail(f"sent status {hello:g} instead of its greeting")
        info = json.loads(self.text)
        if not info.get("ok"):
            msg = " ".join(str(info.get("error", "")).split())[:400]
            self.close()
            raise PluginFailure(f"the plug-in {spec!r} could not be built in its process: {msg}")
        self.info: dict[str, Any] = info

    # the hot path: one write, one poll, one read
    def receive(self, timeout: float, doing: str) -> float:
        """Wait up to ``timeout`` s for a response; its status (text in :attr:`text`)."""
        self.text = ""
        view, need, got = self.resp_bytes, RESP_SIZE * 8, 0
        while got < need:
            if not self.poll.poll(int(timeout * 1000.0) + 1):
                self.kill()
                raise PluginFailure(
                    f"the plug-in {self.spec!r} gave no answer within {timeout:g} s while "
                    f"{doing} (its deadline); its process was killed"
                )
            k = os.readv(self.r, [view[got:]])
            if k == 0:
                self.fail_died(doing)
            got += k
        status = self.resp[0]
        if status in (ST_RAISED, ST_EXIT, ST_HELLO, ST_BAD, ST_BAD_CMD):
            n = self.resp[1]
            if not (0 <= n <= MAX_TEXT and n == int(n)):
                self.fail(f"announced a message of {n!r} bytes")
            self.text = self._read_text(int(n), timeout, doing)
        elif status != ST_OK:
            self.fail(f"answered with an unknown status {status!r}")
        return status

    def _read_text(self, n: int, timeout: float, doing: str) -> str:
        buf = bytearray(n)
        view, got = memoryview(buf), 0
        while got < n:
            if not self.poll.poll(int(timeout * 1000.0) + 1):
                self.kill()
                raise PluginFailure(f"the plug-in {self.spec!r} stopped mid-message while {doing}")
            k = os.readv(self.r, [view[got:]])
            if k == 0:
                self.fail_died(doing)
            got += k
        return buf.decode("utf-8", "replace")

    def send(self, req: np.ndarray, doing: str) -> None:
        try:
            os.write(self.w, req)
        except OSError:  # BrokenPipeError: the child is gone
            self.fail_died(doing)

    def fail_died(self, doing: str) -> None:
        try:
            rc = self.proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            rc = None
        self.kill()
        if rc is None:
            how = "closed its pipe"
        elif rc < 0:
            try:
                how = f"was killed by {signal.Signals(-rc).name}"
            except ValueError:
                how = f"was killed by signal {-rc}"
        else:
            how = f"exited with code {rc}"
        tail = _last_line(self.log_path, self.log_start)
        raise PluginFailure(
            f"the plug-in {self.spec!r} process {how} while {doing}"
            + (f" (its last output: {tail})" if tail else "")
        )

    def fail(self, what: str) -> None:
        self.kill()
        raise PluginFailure(f"the plug-in {self.spec!r} broke the protocol: it {what}")

    def kill(self) -> None:
        """Kill the child (idempotent) and close the pipes."""
        if not self.dead:
            self.dead = "killed"
            with contextlib.suppress(OSError):
                self.proc.kill()
            with contextlib.suppress(Exception):
                self.proc.wait(timeout=5.0)
            for fd in (self.w, self.r):
                with contextlib.suppress(OSError):
                    os.close(fd)

    def close(self) -> None:
        """Ask the child to quit, then make sure it is gone."""
        if not self.dead:
            req = np.zeros(REQ_SIZE)
            req[0] = OP_QUIT
            with contextlib.suppress(OSError):
                os.write(self.w, req)
            with contextlib.suppress(Exception):
                self.proc.wait(timeout=1.0)
        self.kill()


_CHILDREN: dict[tuple[str, float, str, IsolationSettings], _Child] = {}


def _child(spec: str, ts: float, observer: str, settings: IsolationSettings) -> _Child:
    key = (spec, ts, observer, settings)
    c = _CHILDREN.get(key)
    if c is None or c.dead or c.proc.poll() is not None:
        if c is not None:
            c.kill()
        c = _CHILDREN[key] = _Child(spec, ts, observer, settings)
    return c


def close_all() -> None:
    """Stop every child this process started (registered with :mod:`atexit`)."""
    for c in list(_CHILDREN.values()):
        c.close()
    _CHILDREN.clear()


import atexit  # noqa: E402  (next to the function it registers)

atexit.register(close_all)


def probe(
    spec: str,
    ts: float = 2e-4,
    observer: str = "displacement",
    settings: IsolationSettings | None = None,
) -> dict[str, Any]:
    """Build a plug-in PC in its own process and return what it said of itself.

    Returns:
        ``{"ok": True, "name", "summary", "uses_geometry", "class"}``.

    Raises:
        PluginFailure: if it cannot be imported or built, or its process fails (one line).
    """
    s = settings or replace(current(), mode="process")
    c = _child(spec, float(ts), observer, s)
    return dict(c.info)


# ------------------------------------------------------------------- the scorer's side
class IsolatedController:
    """A plug-in PC running in a child process, driven like an in-process PC.

    Args:
        spec: The plug-in: an entry-point name or ``"package.module:Class"``.
        ts: Sample period (s).
        observer: ``"displacement"`` or ``"power"``.
        settings: Deadlines and log folder; :func:`current` when omitted.

    Raises:
        PluginFailure: if the plug-in cannot be built in its process (one line).
    """

    kernel = None
    isolated = True

    def __init__(
        self,
        spec: str,
        ts: float = 2e-4,
        observer: str = "displacement",
        settings: IsolationSettings | None = None,
    ) -> None:
        self.spec = spec
        self.ts = float(ts)
        self.observer = observer
        self.settings = replace(settings or current(), mode="process")
        self._c = _child(spec, self.ts, observer, self.settings)
        info = self._c.info
        self.name = str(info.get("name") or spec)
        self.summary = str(info.get("summary") or "")
        self.uses_geometry = bool(info.get("uses_geometry"))
        self._req = np.zeros(REQ_SIZE)
        self._energy = 0.0
        self._n = 0
        self._t_end = math.inf
        self._first = True
        self._res = Dissipation(self._c.resp[1:4])  # the command is read where it lands

    @property
    def energy(self) -> float:
        """The plug-in's observer energy after its last tick (J), as it reported it."""
        return self._energy

    def reset(self, energy: float = 0.0) -> None:
        """Start an episode: the child's PC reset to ``energy`` J; the episode's wall-clock
        limit starts now. A child that failed in an earlier episode is replaced first.

        Raises:
            PluginFailure: if the child cannot be (re)started or does not answer.
        """
        c = self._c
        if c.dead or c.proc.poll() is not None:
            c = self._c = _child(self.spec, self.ts, self.observer, self.settings)
            self._res.f_cmd = c.resp[1:4]
            self._first = True
        req = self._req
        req.fill(0.0)
        req[0] = OP_RESET
        req[1] = float(energy)
        c.send(req, "resetting")
        status = c.receive(self._timeout(), "resetting")
        if status != ST_OK:
            self._raise(status, c, "reset")
        self._energy = float(energy)
        self._res.f_cmd = c.resp[1:4]  # after a bad command, the view again
        self._n = 0
        self._t_end = time.monotonic() + self.settings.episode_timeout
        req[0] = OP_STEP

    def set_geometry(self, pull_dir: object, inertia: object = KEEP) -> None:
        """Hand the PC this tick's port geometry (sent with the next ``step``).

        Args:
            pull_dir: A 3-vector or ``None`` (see
                :meth:`haptic_gym.passivity.PassivityController.set_geometry`).
            inertia: ``None``, a scalar, a 3x3 matrix, or omitted (kept).
        """
        req = self._req
        if pull_dir is None:
            req[R_PULL_OP] = 1.0
        else:
            req[R_PULL_OP] = 2.0
            req[R_PULL : R_PULL + 3] = pull_dir
        if inertia is not KEEP:
            if inertia is None:
                req[R_INERTIA_OP] = 1.0
            elif np.ndim(inertia) == 0:
                req[R_INERTIA_OP] = 2.0
                req[R_INERTIA] = float(inertia)  # type: ignore[arg-type]
            else:
                req[R_INERTIA_OP] = 3.0
                req[R_INERTIA : R_INERTIA + 9] = np.asarray(inertia, dtype=float).reshape(9)

    def step(
        self,
        f_ref: np.ndarray,
        v: np.ndarray,
        f_max: np.ndarray,
        dx: np.ndarray | None = None,
        f_held: np.ndarray | None = None,
    ) -> Dissipation:
        """One tick in the child (see :meth:`PassivityController.step`).

        Raises:
            PluginFailure: the child failed, missed its deadline, or the episode overran its
                wall-clock limit.
            RuntimeError: the plug-in's ``step`` raised: a subclass named as the plug-in's
                exception type, with its message (one line).
        """
        req = self._req
        req[1:4] = f_ref
        req[4:7] = v
        req[7:10] = f_max
        if dx is None:
            req[R_DX] = 0.0
        else:
            req[R_DX] = 1.0
            req[10:13] = dx
        if f_held is None:
            req[R_HELD] = 0.0
        else:
            req[R_HELD] = 1.0
            req[13:16] = f_held
        c = self._c
        n = self._n = self._n + 1
        if not (n & 255) and time.monotonic() > self._t_end:
            c.kill()
            raise PluginFailure(
                f"the plug-in {self.spec!r} overran the episode's wall-clock limit of "
                f"{self.settings.episode_timeout:g} s (after {n} ticks); its process was killed"
            )
        c.send(req, "stepping")
        status = c.receive(self._timeout(), "stepping")
        self._first = False  # the first call of a new child may load compiled code
        req[R_PULL_OP] = 0.0
        req[R_INERTIA_OP] = 0.0
        res = self._res
        if status != ST_OK:
            if status == ST_BAD_CMD:  # not three numbers: the loop names it, as in-process
                try:
                    res.f_cmd = json.loads(c.text)
                except ValueError:
                    res.f_cmd = c.text
                return res
            self._raise(status, c, "step")
        _, _, _, _, res.energy, res.dissipated, res.alpha, res.alpha_o, self._energy = (
            c.resp.tolist()
        )
        return res

    def dissipate(self, *args: Any, **kwargs: Any) -> Dissipation:
        """Not available across the boundary: an isolated plug-in runs through ``step``."""
        raise NotImplementedError("an isolated plug-in PC is driven through step() only")

    def close(self) -> None:
        """Stop the child (it is otherwise kept for the next episode in this process)."""
        self._c.close()
        _CHILDREN.pop((self.spec, self.ts, self.observer, self.settings), None)

    def _timeout(self) -> float:
        s = self.settings
        return s.startup_timeout if self._first else s.call_timeout

    def _raise(self, status: float, c: _Child, call: str) -> None:
        msg = " ".join(c.text.split())[:300]
        if status == ST_RAISED:  # "Type: message": raised here under the plug-in's type name
            kind, _, text = msg.partition(": ")
            raise _remote_error(kind)(text)
        c.kill()
        if status == ST_EXIT:
            raise PluginFailure(
                f"the plug-in {self.spec!r} tried to end its process in {call}: {msg}"
            )
        raise PluginFailure(f"the plug-in {self.spec!r} failed in {call}: {msg}")


_REMOTE_ERRORS: dict[str, type] = {}


def _remote_error(kind: str) -> type:
    """An exception class named as the one the plug-in raised in its process (a
    ``RuntimeError`` here), so that the loop's message names the plug-in's own type."""
    name = kind if kind.isidentifier() else "PluginError"
    cls = _REMOTE_ERRORS.get(name)
    if cls is None:
        cls = _REMOTE_ERRORS[name] = type(name, (RuntimeError,), {"__module__": __name__})
    return cls


def _log_path(spec: str, log_dir: str | None) -> str:
    safe = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in spec)[:80]
    folder = log_dir or tempfile.gettempdir()
    os.makedirs(folder, exist_ok=True)
    return os.path.join(folder, f"plugin-{safe}.log")


def _last_line(path: str, start: int = 0) -> str:
    """The last non-empty line a child wrote to its log after byte ``start`` (at most 200
    characters), ``""`` if none."""
    try:
        with open(path, "rb") as f:
            f.seek(0, os.SEEK_END)
            size = f.tell()
            f.seek(max(start, size - 4096))
            lines = [ln.strip() for ln in f.read().decode("utf-8", "replace").splitlines()]
    except OSError:
        return ""
    lines = [ln for ln in lines if ln]
    return lines[-1][:200] if lines else ""
