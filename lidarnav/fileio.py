"""Atomic writes: every output goes to a temporary file beside the target and is renamed into place."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_bytes(path, data: bytes) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
            os.fchmod(f.fileno(), 0o666 & ~_umask())  # mkstemp makes 0600; give the mode a plain open() would
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return path


def atomic_write_text(path, text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))


def yaml_safe_load(text: str):
    """``yaml.safe_load`` through libyaml's C parser when PyYAML has it (the same safe constructor, about ten times
    faster on a 10,000-solid scene); the pure-Python safe loader otherwise."""
    import yaml

    loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)(text)
    try:
        return loader.get_single_data()
    finally:
        loader.dispose()


def yaml_safe_dump(data, **kw) -> str:
    """``yaml.safe_dump`` through libyaml's C emitter when PyYAML has it (the same safe representer)."""
    import yaml

    return yaml.dump(data, Dumper=getattr(yaml, "CSafeDumper", yaml.SafeDumper), **kw)


def read_yaml_mapping(path, what: str, fields: str) -> dict:
    """A YAML file that must hold a mapping (an empty file is ``{}``); ``ConfigError`` naming the file otherwise:
    ``"<path>: cannot read <what>: <why>"`` or ``"<path>: expected a mapping of <fields> fields"``."""
    import yaml

    from lidarnav.errors import ConfigError

    path = Path(path)
    try:
        d = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as e:
        raise ConfigError(f"{path}: cannot read {what}: {e}") from e
    if not isinstance(d, dict):
        raise ConfigError(f"{path}: expected a mapping of {fields} fields")
    return d
