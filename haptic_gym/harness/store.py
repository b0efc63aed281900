"""The results file: append-only JSON lines, each sealed by a SHA-256 of its canonical form,
repaired on load (what is removed is kept in a side file), locked per run.

Every finished episode is one line of ``<out>/results.jsonl``, flushed and fsynced, so a killed
run loses at most the episodes still running. A line is the record's canonical form
(:func:`canonical`: ``json.dumps(sort_keys=True)``, ASCII, no NaN) with one more field,
``sha256``, the SHA-256 of the canonical form of the rest (:func:`seal`). A line is valid only if
it parses, its digest matches and it *is* the canonical form of what it parses to, so any
change of a byte (whitespace and key order included) is detected. The digest is unkeyed:
whoever edits a record can recompute it; the digest of the whole file in the report header
(:func:`file_digest`, written by :mod:`haptic_gym.leaderboard.report`) and ``leaderboard
verify``'s re-runs are what catch such an edit.

Legacy lines (before SHA-256 records: a ``crc`` field, the CRC-32 of the rest) are read and
counted in :attr:`ResultsStore.legacy`; a repairing load rewrites them sealed. The committed
references (``docs/reference/*.jsonl.gz``) are legacy files, read without repair.

:meth:`ResultsStore.load` drops a line that is not valid JSON, lacks a field or fails its
check; with ``repair`` it rewrites the file without it and appends it, with the time and the
reason, to ``<file>.rejected`` (:data:`REJECTED_SUFFIX`): nothing is deleted.
"""

from __future__ import annotations

import base64
import contextlib
import hashlib
import json
import os
import zlib
from collections.abc import Iterator, Mapping
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from haptic_gym.harness.episode import Episode

#: Name of the results file inside the output folder.
RESULTS_FILE = "results.jsonl"
#: The field of a record holding the SHA-256 of the canonical form of the rest.
DIGEST_FIELD = "sha256"
#: The field of a legacy record holding the CRC-32 of the rest.
LEGACY_FIELD = "crc"
#: Suffix of the side file a repairing load moves the lines it removes to.
REJECTED_SUFFIX = ".rejected"


def canonical(rec: Mapping[str, Any]) -> bytes:
    """The canonical form of a record without its checksum fields: sorted keys at every level,
    the default separators of ``json.dumps``, ASCII escapes, no NaN or infinity.

    Raises:
        ValueError: for a non-finite float; TypeError for a value JSON cannot hold.
    """
    body = {k: v for k, v in rec.items() if k not in (DIGEST_FIELD, LEGACY_FIELD)}
    return json.dumps(body, sort_keys=True, allow_nan=False).encode("ascii")


def record_digest(rec: Mapping[str, Any]) -> str:
    """SHA-256 (hex) of :func:`canonical` ``(rec)``."""
    return hashlib.sha256(canonical(rec)).hexdigest()


def seal(rec: Mapping[str, Any]) -> dict[str, Any]:
    """The record as stored: its fields (any old checksum dropped) and its :data:`DIGEST_FIELD`.

    Example:
        >>> r = seal({"b": 1, "a": [1.5, None]})
        >>> r["sha256"] == record_digest({"a": [1.5, None], "b": 1})
        True
    """
    body = {k: v for k, v in rec.items() if k not in (DIGEST_FIELD, LEGACY_FIELD)}
    body[DIGEST_FIELD] = record_digest(body)
    return body


def sealed_line(rec: Mapping[str, Any]) -> bytes:
    """The line of a record (without the newline): the canonical form of :func:`seal` ``(rec)``."""
    return json.dumps(seal(rec), sort_keys=True, allow_nan=False).encode("ascii")


def file_digest(path: str | os.PathLike) -> dict[str, Any]:
    """What a report records of a results file: ``{"file", "sha256", "bytes", "lines"}``
    (SHA-256 of its bytes; the file name without its folder)."""
    raw = Path(path).read_bytes()
    return {
        "file": Path(path).name,
        "sha256": hashlib.sha256(raw).hexdigest(),
        "bytes": len(raw),
        "lines": sum(1 for ln in raw.split(b"\n") if ln.strip()),
    }


def _crc(rec: Mapping[str, Any]) -> str:
    """The legacy CRC-32 of a record (every field but ``crc``)."""
    body = {k: v for k, v in rec.items() if k != LEGACY_FIELD}
    s = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return f"{zlib.crc32(s.encode()):08x}"


def check_line(line: bytes) -> tuple[dict[str, Any] | None, str, bool]:
    """Judge one line of a results file.

    Returns:
        ``(record, "", legacy)`` for a valid line (``legacy``: a CRC-32 line), else
        ``(None, reason, False)`` with a short reason (``"SHA-256 mismatch"``, ...).
    """
    try:
        rec = json.loads(line)
    except ValueError:
        return None, "not JSON (truncated or edited)", False
    if not isinstance(rec, dict):
        return None, "not a record", False
    legacy = False
    try:
        if DIGEST_FIELD in rec:
            if rec[DIGEST_FIELD] != record_digest(rec):
                return None, "SHA-256 mismatch (edited)", False
            if json.dumps(rec, sort_keys=True, allow_nan=False).encode("ascii") != line:
                return None, "not in canonical form (edited)", False
        elif LEGACY_FIELD in rec:
            if rec[LEGACY_FIELD] != _crc(rec):
                return None, "CRC-32 mismatch (edited)", False
            legacy = True
        else:
            return None, "no checksum", False
        record_key(rec)
    except (ValueError, KeyError, TypeError, UnicodeEncodeError):
        return None, "not a record (bad or missing key fields)", False
    if "metrics" not in rec or "error" not in rec:
        return None, "missing fields (metrics, error)", False
    return rec, "", legacy


def record_key(rec: Mapping[str, Any]) -> tuple[str, str, str, str, int, float, str]:
    """The key of a stored record (see :meth:`Episode.key`)."""
    return Episode.from_dict(rec).key()


class ResultsStore:
    """The append-only results file (JSON lines, one finished episode each).

    Args:
        path: The ``.jsonl`` file; created with its folder if missing.
    """

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        self.repaired = 0  #: bad lines dropped by the last :meth:`load`
        self.rejected: list[tuple[int, str]] = []  #: ``(line number, reason)`` of those
        self.legacy = 0  #: valid legacy (CRC-32) lines read by the last :meth:`load`
        self.rejected_path = self.path.with_name(self.path.name + REJECTED_SUFFIX)
        self._fh: Any = None

    def load(self, repair: bool = True) -> list[dict[str, Any]]:
        """Read every valid record; with ``repair``, rewrite the file without the invalid lines
        (moved to :attr:`rejected_path`) and with its legacy lines sealed.

        Args:
            repair: Rewrite the file (``False``: only count the bad lines in :attr:`repaired`
                and :attr:`rejected`, as ``leaderboard verify`` does with a file it checks).

        Returns:
            The valid records in file order.
        """
        self.repaired = 0
        self.rejected = []
        self.legacy = 0
        if not self.path.exists():
            return []
        raw = self.path.read_bytes()
        good: list[dict[str, Any]] = []
        lines: list[bytes] = []
        bad: list[tuple[int, str, bytes]] = []
        for no, line in enumerate(raw.split(b"\n"), start=1):
            if not line.strip():
                continue
            rec, reason, legacy = check_line(line)
            if rec is None:
                bad.append((no, reason, line))
                continue
            self.legacy += legacy
            good.append(rec)
            lines.append(sealed_line(rec) if legacy else line)
        self.repaired = len(bad)
        self.rejected = [(no, why) for no, why, _ in bad]
        if repair and (bad or self.legacy or (raw and not raw.endswith(b"\n"))):
            if bad:
                self._reject(bad)
            tmp = self.path.with_suffix(".jsonl.tmp")
            with open(tmp, "wb") as f:
                f.write(b"".join(ln + b"\n" for ln in lines))
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, self.path)
        return good

    def _reject(self, bad: list[tuple[int, str, bytes]]) -> None:
        """Append the removed lines to :attr:`rejected_path` (one JSON line each: when, why,
        the line number and the line, as text or base64 when it is not UTF-8), fsynced."""
        when = datetime.now(timezone.utc).isoformat(timespec="seconds")
        with open(self.rejected_path, "a", encoding="utf-8") as f:
            for no, why, line in bad:
                entry: dict[str, Any] = {"rejected": when, "reason": why, "line_no": no}
                try:
                    entry["line"] = line.decode("utf-8")
                except UnicodeDecodeError:
                    entry["line_base64"] = base64.b64encode(line).decode("ascii")
                f.write(json.dumps(entry, sort_keys=True) + "\n")
            f.flush()
            os.fsync(f.fileno())

    def append(self, rec: Mapping[str, Any]) -> None:
        """Append one record as a line, then flush and fsync."""
        if self._fh is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fh = open(self.path, "a", encoding="utf-8")
        self._fh.write(sealed_line(rec).decode("ascii") + "\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def close(self) -> None:
        """Close the file (appending reopens it)."""
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    @contextlib.contextmanager
    def lock(self) -> Iterator[None]:
        """Hold an exclusive lock on ``<path>.lock`` so two runs never write one file.

        Raises:
            RuntimeError: if another process holds it.
        """
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not on POSIX
            yield
            return
        with open(self.path.with_suffix(".lock"), "w") as lf:
            try:
                fcntl.flock(lf, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                raise RuntimeError(
                    f"another run is writing {self.path}; wait for it or use --out"
                ) from None
            try:
                yield
            finally:
                fcntl.flock(lf, fcntl.LOCK_UN)
