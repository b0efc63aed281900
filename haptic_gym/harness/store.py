"""The results file: append-only JSON lines with a CRC-32 each, repaired on load, locked per run.

Every finished episode is one line of ``<out>/results.jsonl``, flushed and fsynced, so a killed
run loses at most the episodes still running. :meth:`ResultsStore.load` drops (and rewrites the
file without) a line that is not valid JSON, lacks a field or fails its CRC.
"""

from __future__ import annotations

import contextlib
import json
import os
import zlib
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

from haptic_gym.harness.episode import Episode

#: Name of the results file inside the output folder.
RESULTS_FILE = "results.jsonl"


def _crc(rec: Mapping[str, Any]) -> str:
    body = {k: v for k, v in rec.items() if k != "crc"}
    s = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return f"{zlib.crc32(s.encode()):08x}"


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
        self._fh: Any = None

    def load(self, repair: bool = True) -> list[dict[str, Any]]:
        """Read every valid record, and rewrite the file without the invalid lines.

        Args:
            repair: Rewrite the file without the invalid lines (``False``: only count them
                in :attr:`repaired`, as ``leaderboard verify`` does with a file it checks).

        Returns:
            The valid records in file order.
        """
        self.repaired = 0
        if not self.path.exists():
            return []
        raw = self.path.read_bytes()
        good: list[dict[str, Any]] = []
        lines: list[bytes] = []
        for line in raw.split(b"\n"):
            if not line.strip():
                continue
            try:
                rec = json.loads(line)
                if not isinstance(rec, dict) or rec.get("crc") != _crc(rec):
                    raise ValueError("bad checksum")
                record_key(rec)
                if "metrics" not in rec or "error" not in rec:
                    raise ValueError("missing fields")
            except (ValueError, KeyError, TypeError):
                self.repaired += 1
                continue
            good.append(rec)
            lines.append(line)
        if repair and (self.repaired or (raw and not raw.endswith(b"\n"))):
            tmp = self.path.with_suffix(".jsonl.tmp")
            with open(tmp, "wb") as f:
                f.write(b"".join(ln + b"\n" for ln in lines))
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, self.path)
        return good

    def append(self, rec: Mapping[str, Any]) -> None:
        """Append one record as a line, then flush and fsync."""
        if self._fh is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fh = open(self.path, "a", encoding="utf-8")
        body = dict(rec)
        body.pop("crc", None)
        body["crc"] = _crc(body)
        self._fh.write(json.dumps(body, sort_keys=True, allow_nan=False) + "\n")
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
