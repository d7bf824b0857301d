"""Resumable record files for long evaluations: a JSON-lines sidecar of the records finished so far.

An evaluation that writes its results to ``FILE`` keeps ``FILE.partial.jsonl`` (:func:`partial_path`) while it
runs. Line 1 is a header ``{"format": FORMAT, "header": {...}}`` holding what the records depend on (controller,
model, episodes, configuration); every following line is one finished record, appended whole in one ``write``
and then flushed and ``fsync``-ed. A process killed at any moment leaves a complete header (it is written to a
temporary file and renamed into place) and complete lines, except perhaps a torn last line without its newline:
that line is dropped on reading and cut off before the next append. A bad line anywhere else is not the trace of
a kill: it is refused with :class:`~lidarnav.errors.CheckpointError` naming the file and the line.

A rerun opens the same sidecar with its own header: when it is equal (after a JSON round trip) the finished
records are returned and the run does only the rest; when it differs the file is refused
(:class:`~lidarnav.errors.CheckpointError` naming the fields that differ) rather than mixing two evaluations.
Once the final results are written the caller removes the sidecar (:meth:`RecordStore.discard`), so a later run
with the same arguments evaluates afresh. One writer per sidecar at a time (an ``flock``).

Records are keyed by ``key`` (a field name or a tuple of field names: ``"episode"``, ``("world", "trial")``).
"""

from __future__ import annotations

import fcntl
import json
import os
from collections.abc import Hashable, Iterable
from pathlib import Path

import numpy as np

from lidarnav.errors import CheckpointError, ConfigError
from lidarnav.fileio import atomic_write_text

__all__ = ["FORMAT", "RecordStore", "discard", "normalise", "partial_path", "read_records"]

FORMAT = "lidarnav-records/1"
SUFFIX = ".partial.jsonl"


def partial_path(out) -> Path:
    """The sidecar of the results file ``out``: ``out`` + ``.partial.jsonl``."""
    out = Path(out)
    return out.with_name(out.name + SUFFIX)


def _lock_path(path: Path) -> Path:
    return path.with_name(path.name + ".lock")


def discard(path) -> None:
    """Remove a sidecar and its lock file (the final results are safely written)."""
    path = Path(path)
    path.unlink(missing_ok=True)
    _lock_path(path).unlink(missing_ok=True)


def _default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, tuple | set | frozenset):
        return list(o)
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def _dumps(obj, sort_keys: bool = True) -> str:
    return json.dumps(obj, sort_keys=sort_keys, separators=(",", ":"), default=_default, allow_nan=True)


def normalise(obj):
    """``obj`` as JSON reads it back (tuples become lists, numpy scalars Python numbers): what a header or a
    record is compared as."""
    return json.loads(_dumps(obj))


def _key_of(rec: dict, key) -> Hashable:
    try:
        if isinstance(key, str):
            k = rec[key]
            return tuple(k) if isinstance(k, list) else k
        return tuple(rec[k] for k in key)
    except KeyError as e:
        raise ConfigError(f"record has no key field {e.args[0]!r}: {sorted(rec)}") from e


def _diff(a: dict, b: dict, prefix: str = "") -> list[str]:
    """The (dotted) keys whose values differ."""
    out = []
    for k in sorted(set(a) | set(b), key=str):
        va, vb = a.get(k), b.get(k)
        if va == vb:
            continue
        if isinstance(va, dict) and isinstance(vb, dict):
            out += _diff(va, vb, f"{prefix}{k}.")
        else:
            out.append(f"{prefix}{k}")
    return out


def read_records(path) -> tuple[dict | None, list[dict], int]:
    """``(header, records, good_bytes)`` of a sidecar: the header (None when the file holds no complete header
    line), the complete records in file order and the byte length of the complete part (a torn last line
    lies beyond it). Raises CheckpointError for a file that is not a record sidecar or has a bad line before the
    last."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return None, [], 0
    except OSError as e:
        raise CheckpointError(f"{path}: unreadable record file ({e})") from e
    lines = data.split(b"\n")
    # every complete line ends with "\n": the piece after the last one is empty, or a torn line from a kill
    complete = lines[:-1]
    good = 0
    header = None
    records: list[dict] = []
    for i, raw in enumerate(complete):
        last = i == len(complete) - 1
        try:
            obj = json.loads(raw.decode("utf-8"))
            if not isinstance(obj, dict):
                raise ValueError(f"a JSON {type(obj).__name__}, not an object")
        except (UnicodeDecodeError, ValueError) as e:
            if last:  # a line cut short and then (by chance) followed by nothing: the kill's trace, dropped
                break
            raise CheckpointError(f"{path}: line {i + 1}: not a JSON record ({e}); the file is damaged") from e
        if i == 0:
            if obj.get("format") != FORMAT or not isinstance(obj.get("header"), dict):
                raise CheckpointError(f"{path}: line 1: not a {FORMAT} header (format {obj.get('format')!r})")
            header = obj["header"]
        else:
            records.append(obj)
        good += len(raw) + 1
    return header, records, good


class RecordStore:
    """The sidecar of one evaluation (see the module docstring). ``done`` maps record keys to the records
    finished by earlier runs (or appended since); :meth:`append` adds one record durably."""

    def __init__(self, path, header: dict, key="episode") -> None:
        self.path = Path(path)
        self.key = key
        self.header = normalise(header)
        self.done: dict[Hashable, dict] = {}
        self.resumed = 0
        self._fd: int | None = None
        self._open()

    # -- opening ------------------------------------------------------------------------------------------
    def _open(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        lock = os.open(_lock_path(self.path), os.O_CREAT | os.O_RDWR, 0o644)
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError as e:
            os.close(lock)
            raise ConfigError(f"{self.path}: another evaluation is writing these records") from e
        self._lock = lock
        try:
            old, records, good = read_records(self.path)
            if old is None:  # absent, or killed before its header was in place: start it
                atomic_write_text(self.path, _dumps({"format": FORMAT, "header": self.header}) + "\n")
            elif old != self.header:
                raise CheckpointError(
                    f"{self.path}: holds records of another evaluation (header fields "
                    f"{', '.join(_diff(old, self.header))} differ); remove it or write to another file"
                )
            else:
                for r in records:
                    self.done[_key_of(r, self.key)] = r
                self.resumed = len(self.done)
                if self.path.stat().st_size != good:  # cut a torn last line off before appending
                    os.truncate(self.path, good)
            self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND)
        except BaseException:
            self._release()
            raise

    def _release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
        if getattr(self, "_lock", None) is not None:
            os.close(self._lock)
            self._lock = None

    # -- use ----------------------------------------------------------------------------------------------
    def __contains__(self, key) -> bool:
        return key in self.done

    def __len__(self) -> int:
        return len(self.done)

    def get(self, key, default=None):
        return self.done.get(key, default)

    def key_of(self, rec: dict) -> Hashable:
        return _key_of(rec, self.key)

    def append(self, rec: dict) -> dict:
        """Write ``rec`` as one line (one ``write``, then flush and fsync); returns it as it reads back."""
        if self._fd is None:
            raise ConfigError(f"{self.path}: record store is closed")
        line = (_dumps(rec, sort_keys=False) + "\n").encode("utf-8")
        view = memoryview(line)
        while view:  # os.write may write less than asked (signals, quotas): finish the line
            n = os.write(self._fd, view)
            view = view[n:]
        os.fsync(self._fd)
        back = json.loads(line)
        self.done[self.key_of(back)] = back
        return back

    def records(self, keys: Iterable[Hashable] | None = None) -> list[dict]:
        """The records in the order of ``keys`` (all of them, in key order, when None)."""
        if keys is None:
            return [self.done[k] for k in sorted(self.done)]
        return [self.done[k] for k in keys]

    def close(self) -> None:
        self._release()

    def discard(self) -> None:
        """Close and remove the sidecar (the final results are safely written)."""
        self._release()
        discard(self.path)

    def __enter__(self) -> RecordStore:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:  # a store dropped without close(): no fd leak
        try:
            self._release()
        except Exception:
            pass
