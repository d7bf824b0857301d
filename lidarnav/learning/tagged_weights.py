"""Weights files of our own format: ``torch.save`` of ``{"format", "version", "state_dict", "meta"}``, written
atomically and read with ``torch.load(weights_only=True)`` (no code runs from a file); a file of another format is
refused naming what it is and what was expected."""

from __future__ import annotations

import io
from pathlib import Path

from lidarnav.errors import CheckpointError

__all__ = ["load_tagged", "save_tagged"]


def save_tagged(path, fmt: str, state_dict: dict, meta: dict, version: int = 1) -> Path:
    import torch

    from lidarnav.fileio import atomic_write_bytes

    buf = io.BytesIO()
    sd = {k: v.detach().cpu() for k, v in state_dict.items()}
    torch.save({"format": fmt, "version": version, "state_dict": sd, "meta": meta}, buf)
    return atomic_write_bytes(Path(path), buf.getvalue())


def load_tagged(path, fmt: str, what: str) -> tuple[dict, dict]:
    """(state_dict, meta) of a ``fmt`` file; ``what`` names the kind of file in the errors."""
    import torch

    p = Path(path)
    if not p.is_file():
        raise CheckpointError(f"{what} {str(path)!r}: no such file")
    try:
        blob = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001 - any unreadable file is the same error to the user
        raise CheckpointError(f"{p}: not a readable {what} file ({type(e).__name__}: {e})") from None
    got = blob.get("format") if isinstance(blob, dict) else None
    if got != fmt:
        raise CheckpointError(f"{p}: not a {what} file (format {got!r}, expected {fmt!r})")
    return blob.get("state_dict") or {}, blob.get("meta") or {}
