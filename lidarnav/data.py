"""Where the public datasets live (BARN, MovingAI, ...): ``$LIDARNAV_DATA`` or ``<repo>/../shared/data``."""

from __future__ import annotations

import os
from pathlib import Path


def data_root() -> Path:
    """The dataset folder: ``$LIDARNAV_DATA`` when set, else ``shared/data`` beside the repository."""
    env = os.environ.get("LIDARNAV_DATA")
    if env:
        return Path(env)
    repo = Path(__file__).resolve().parent.parent
    return repo.parent / "shared" / "data"


def data_path(*parts: str) -> Path:
    """A path inside :func:`data_root` (it may not exist; callers check)."""
    return data_root().joinpath(*parts)
