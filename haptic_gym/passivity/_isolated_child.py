"""The child side of :mod:`haptic_gym.passivity.isolation`: one plug-in PC in its own process.

Started as ``python -c "...main()" R W SPEC TS OBSERVER``: it reads fixed-size requests from
file descriptor ``R`` and writes responses to ``W``; its stdout and stderr are the scorer's log
file. It greets with the PC's name, summary, class and whether it reads geometry, then answers
``reset`` and ``step`` until told to quit or its pipe closes.
"""

from __future__ import annotations

import json
import os
import sys
from typing import Any

import numpy as np


def _die_with_parent() -> None:
    """Ask Linux to kill this process when its parent dies (a hung plug-in cannot outlive it)."""
    try:
        import ctypes
        import signal

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG
    except Exception:  # not Linux: the closed pipe still ends a well-behaved child
        pass


#: x86-64 system calls a plug-in's process may not make once its PC is built (errno EPERM):
#: open, openat, openat2, creat (files: the results store among them), socket, connect,
#: execve, execveat, fork, vfork (clone is allowed for threads only, clone3 answers ENOSYS so
#: that the C library falls back to clone), ptrace, process_vm_readv/writev, kill, tkill,
#: tgkill, pidfd_send_signal, pidfd_open (other processes, the scorer included).
DENIED_X86_64 = (2, 257, 437, 85, 41, 42, 59, 322, 57, 58, 101, 310, 311, 62, 200, 234, 424, 434)
_CLONE, _CLONE3, _CLONE_THREAD = 56, 435, 0x10000


def _seccomp_program() -> bytes:
    """The classic-BPF seccomp filter of :data:`DENIED_X86_64` (x86-64 only; another
    architecture's calls are allowed, since their numbers differ)."""
    import errno
    import struct

    ld, jeq, jset, ret = 0x20, 0x15, 0x45, 0x06  # BPF_LD|W|ABS, JMP|JEQ|K, JMP|JSET|K, RET|K
    allow, err = 0x7FFF0000, 0x00050000  # SECCOMP_RET_ALLOW, SECCOMP_RET_ERRNO

    def op(code: int, jt: int, jf: int, k: int) -> bytes:
        return struct.pack("HBBI", code, jt, jf, k)

    prog = [op(ld, 0, 0, 4), op(jeq, 1, 0, 0xC000003E), op(ret, 0, 0, allow), op(ld, 0, 0, 0)]
    # clone: allowed with CLONE_THREAD (a thread), refused otherwise (a process)
    prog += [op(jeq, 0, 4, _CLONE), op(ld, 0, 0, 16), op(jset, 1, 0, _CLONE_THREAD)]
    prog += [op(ret, 0, 0, err | errno.EPERM), op(ret, 0, 0, allow), op(ld, 0, 0, 0)]
    prog += [op(jeq, 0, 1, _CLONE3), op(ret, 0, 0, err | errno.ENOSYS)]
    for nr in DENIED_X86_64:
        prog += [op(jeq, 0, 1, nr), op(ret, 0, 0, err | errno.EPERM)]
    prog.append(op(ret, 0, 0, allow))
    return b"".join(prog)


def confine() -> str:
    """Forbid this process files, sockets, new processes and signals to others (seccomp, Linux
    x86-64), once the plug-in is imported and built.

    Returns:
        ``"seccomp"``, or why the process is not confined (another OS or architecture, or a
        kernel that refuses the filter).
    """
    import ctypes
    import platform

    if not sys.platform.startswith("linux") or platform.machine() not in ("x86_64", "AMD64"):
        here = f"{sys.platform} {platform.machine()}"
        return f"not confined: the seccomp filter is written for Linux x86-64, this is {here}"
    code = _seccomp_program()
    buf = ctypes.create_string_buffer(code, len(code))

    class _Prog(ctypes.Structure):
        _fields_ = [("len", ctypes.c_ushort), ("filter", ctypes.c_void_p)]

    prog = _Prog(len(code) // 8, ctypes.cast(buf, ctypes.c_void_p))
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(38, 1, 0, 0, 0) != 0:  # PR_SET_NO_NEW_PRIVS
        return f"not confined: PR_SET_NO_NEW_PRIVS failed (errno {ctypes.get_errno()})"
    if libc.prctl(22, 2, ctypes.byref(prog), 0, 0) != 0:  # PR_SET_SECCOMP, MODE_FILTER
        return f"not confined: the kernel refused the seccomp filter (errno {ctypes.get_errno()})"
    return "seccomp"


def _shown(f: Any) -> str:
    """A bad command as JSON (its numbers) or, failing that, its ``repr`` (200 characters)."""
    try:
        return json.dumps(np.asarray(f, dtype=float).tolist())
    except (TypeError, ValueError):
        return repr(f)[:200]


def _send(w: int, resp: np.ndarray, status: float, text: str = "") -> None:
    data = text.encode("utf-8", "replace")[:65536]
    resp[0] = status
    if status != 0.0:
        resp[1] = float(len(data))
    os.write(w, resp.tobytes() + data if data or status != 0.0 else resp)


def _greet(spec: str, ts: float, observer: str) -> tuple[Any, dict[str, Any]]:
    from haptic_gym.passivity import make_controller

    pc = make_controller(spec, ts=ts, observer=observer)
    cls = type(pc)
    if vars(cls).get("kernel"):  # a built-in class named by path: its compiled form
        _warm_up(spec, ts, observer)
    return pc, {
        "ok": True,
        "name": str(getattr(pc, "name", "") or cls.__name__),
        "summary": str(getattr(pc, "summary", "") or ""),
        "uses_geometry": bool(getattr(pc, "uses_geometry", False)),
        "class": f"{cls.__module__}:{cls.__qualname__}",
    }


def _warm_up(spec: str, ts: float, observer: str) -> None:
    """Run a few dissipating ticks on a second instance, so that loading a compiled form (a
    class with its own ``kernel``) is not charged to the first call's deadline."""
    from haptic_gym.passivity import make_controller

    try:
        pc = make_controller(spec, ts=ts, observer=observer)
        pc.reset(-1e-3)
        z = np.zeros(3)
        for _ in range(3):
            pc.step(np.ones(3), np.full(3, 0.1), np.full(3, 10.0), z, z)
    except Exception:  # its own episode will say what is wrong
        pass


def main() -> None:
    """Serve one plug-in PC over the pipes named on the command line."""
    _die_with_parent()
    from haptic_gym.passivity.base import KEEP
    from haptic_gym.passivity.isolation import (
        OP_QUIT,
        OP_RESET,
        OP_STEP,
        R_DX,
        R_HELD,
        R_INERTIA,
        R_INERTIA_OP,
        R_PULL,
        R_PULL_OP,
        REQ_SIZE,
        RESP_SIZE,
        ST_BAD,
        ST_BAD_CMD,
        ST_EXIT,
        ST_HELLO,
        ST_RAISED,
    )

    r, w = int(sys.argv[1]), int(sys.argv[2])
    spec, ts, observer = sys.argv[3], float(sys.argv[4]), sys.argv[5]
    resp = np.zeros(RESP_SIZE)
    try:
        pc, info = _greet(spec, ts, observer)
    except BaseException as exc:
        _send(w, resp, ST_HELLO, json.dumps({"ok": False, "error": f"{type(exc).__name__}: {exc}"}))
        sys.stdout.flush()
        os._exit(1)
    info["confinement"] = confine()
    _send(w, resp, ST_HELLO, json.dumps(info))
    req = np.zeros(REQ_SIZE)
    view = memoryview(req).cast("B")
    need = REQ_SIZE * 8
    f_ref, v, f_max = req[1:4], req[4:7], req[7:10]
    dx_buf, held_buf = req[10:13], req[13:16]
    pull = np.zeros(3)
    has_pull = False
    ok = np.zeros(RESP_SIZE)  # status ST_OK (0) in slot 0
    cmd, tail = ok[1:4], ok[4:9]
    while True:
        got = 0
        while got < need:
            k = os.readv(r, [view[got:]])
            if k == 0:  # the scorer is gone
                os._exit(0)
            got += k
        op = req[0]
        try:
            if op == OP_STEP:
                p_op, i_op = req[R_PULL_OP], req[R_INERTIA_OP]
                if p_op or i_op:
                    if p_op == 2.0:
                        pull[:] = req[R_PULL : R_PULL + 3]
                        has_pull = True
                    elif p_op == 1.0:
                        has_pull = False
                    if i_op == 1.0:
                        inertia: Any = None
                    elif i_op == 2.0:
                        inertia = float(req[R_INERTIA])
                    elif i_op == 3.0:
                        inertia = req[R_INERTIA : R_INERTIA + 9].reshape(3, 3).copy()
                    else:
                        inertia = KEEP
                    pc.set_geometry(pull if has_pull else None, inertia)
                res = pc.step(
                    f_ref,
                    v,
                    f_max,
                    dx_buf if req[R_DX] else None,
                    held_buf if req[R_HELD] else None,
                )
                try:
                    cmd[:] = res.f_cmd  # no f_cmd (not a Dissipation) is a bad command too
                except (AttributeError, TypeError, ValueError):  # not three numbers: say so
                    _send(w, resp, ST_BAD_CMD, _shown(getattr(res, "f_cmd", res)))
                    continue
                tail[:] = (res.energy, res.dissipated, res.alpha, res.alpha_o, pc.energy)
                os.write(w, ok)
            elif op == OP_RESET:
                pc.reset(float(req[1]))
                ok[1:] = 0.0
                ok[8] = pc.energy
                os.write(w, ok)
            elif op == OP_QUIT:
                os._exit(0)
            else:
                _send(w, resp, ST_BAD, f"unknown request {op!r}")
        except Exception as exc:
            _send(w, resp, ST_RAISED, f"{type(exc).__name__}: {exc}")
        except BaseException as exc:  # sys.exit, KeyboardInterrupt: report, then end
            _send(w, resp, ST_EXIT, f"{type(exc).__name__}: {exc}")
            os._exit(1)
