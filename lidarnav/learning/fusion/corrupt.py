"""Paper 002 §6's data corruptions: one registry of named, seeded conditions for offline data and live frames.

A condition corrupts one raw sample: the camera frame ``(3, 120, 160)`` float32 in 0..255 and the LiDAR range
image ``(1, 900, 16)`` float32 in metres (0 = no return, as a VLP-16 driver reports it), *before* normalisation,
exactly as a failing sensor would. :func:`apply` is the one function the offline evaluation
(:mod:`lidarnav.eval.fusion_eval`) and the closed-loop laps (live frames from ``Camera`` / ``Lidar3D``) call.

Kinds (§6.3), each for ``camera``, ``lidar`` or ``both`` where it makes sense:

- ``off``: every element zero (§6.3.1: "turning all the pixels of that modality to zero"); ``camera_off`` is
  Table 7's "LiDAR only" column, ``lidar_off`` its "Camera only".
- ``occluded_<pos>``: a region set to zero (§6.3.2). Camera: ``left`` / ``right`` third, ``top`` / ``bottom``
  half, ``center`` (the middle half of both axes). LiDAR (axis 1 = azimuth from the right, axis 2 = ring):
  ``right`` / ``center`` / ``left`` third of the 180°, ``low`` / ``high`` half of the rings. The bare
  ``occluded`` draws one of the positions per sample.
- ``brightness`` / ``contrast`` / ``saturation`` (camera, §6.3.3): alpha blending of the image with an all-black
  image, with an image of its mean intensity, with its own grayscale image; α ~ U(0, 1) per sample.
- ``additive``: noise U(-A, A) with A = half the maximum amplitude (255 for the camera, the frame's largest range
  for the LiDAR) added, then clipped to [0, max] (§6.3.4).
- ``multiplicative``: every element times U(0, 1).
- ``salt_pepper``: :data:`SALT_PEPPER_FRACTION` of the pixels (all channels of a pixel together) set to 0 or max.

Names are ``<target>_<kind>`` (``camera_off``, ``lidar_occluded_left``, ``both_additive``, ...) plus ``clean``;
:data:`CONDITIONS` holds them in a stable order, :data:`PAPER_COLUMNS` the seven of Tables 7-8.
Seeding: :func:`sample_rng` gives the generator of sample ``index`` under ``condition`` for a run seed, so a
sample is corrupted the same way whatever the batch or worker it lands in.
"""

from __future__ import annotations

import zlib
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from lidarnav.errors import ConfigError

__all__ = ["CONDITIONS", "PAPER_COLUMNS", "Condition", "apply", "condition", "resolve", "sample_rng"]

SALT_PEPPER_FRACTION = 0.1
CAMERA_MAX = 255.0


def _region(shape: tuple[int, int], pos: str, modality: str) -> tuple[slice, slice]:
    h, w = shape
    if modality == "camera":
        return {
            "left": (slice(None), slice(0, w // 3)),
            "right": (slice(None), slice(w - w // 3, w)),
            "top": (slice(0, h // 2), slice(None)),
            "bottom": (slice(h - h // 2, h), slice(None)),
            "center": (slice(h // 4, h - h // 4), slice(w // 4, w - w // 4)),
        }[pos]
    return {  # LiDAR: axis 0 = azimuth (0 = right edge), axis 1 = ring (0 = lowest)
        "right": (slice(0, h // 3), slice(None)),
        "center": (slice(h // 3, h - h // 3), slice(None)),
        "left": (slice(h - h // 3, h), slice(None)),
        "low": (slice(None), slice(0, w // 2)),
        "high": (slice(None), slice(w - w // 2, w)),
    }[pos]


CAMERA_POSITIONS = ("left", "right", "top", "bottom", "center")
LIDAR_POSITIONS = ("right", "center", "left", "low", "high")


def _off(x: np.ndarray, rng, modality: str) -> np.ndarray:
    return np.zeros_like(x)


def _occluder(pos: str | None) -> Callable:
    def f(x: np.ndarray, rng, modality: str) -> np.ndarray:
        positions = CAMERA_POSITIONS if modality == "camera" else LIDAR_POSITIONS
        p = positions[int(rng.integers(len(positions)))] if pos is None else pos
        y = x.copy()
        a, b = _region(x.shape[1:], p, modality)
        y[:, a, b] = 0.0
        return y

    return f


def _peak(x: np.ndarray, modality: str) -> float:
    return CAMERA_MAX if modality == "camera" else float(max(x.max(), 1e-6))


def _brightness(x, rng, modality):
    a = rng.uniform(0.0, 1.0)
    return (a * x).astype(np.float32)


def _contrast(x, rng, modality):
    a = rng.uniform(0.0, 1.0)
    gray_mean = float(_gray(x).mean())
    return (a * x + (1.0 - a) * gray_mean).astype(np.float32)


def _gray(x: np.ndarray) -> np.ndarray:
    return 0.299 * x[0] + 0.587 * x[1] + 0.114 * x[2]


def _saturation(x, rng, modality):
    a = rng.uniform(0.0, 1.0)
    return (a * x + (1.0 - a) * _gray(x)[None]).astype(np.float32)


def _additive(x, rng, modality):
    m = _peak(x, modality)
    noise = rng.uniform(-0.5 * m, 0.5 * m, x.shape)
    return np.clip(x + noise, 0.0, m).astype(np.float32)


def _multiplicative(x, rng, modality):
    return (x * rng.uniform(0.0, 1.0, x.shape)).astype(np.float32)


def _salt_pepper(x, rng, modality):
    m = _peak(x, modality)
    y = x.copy()
    u = rng.random(x.shape[1:])
    y[:, u < 0.5 * SALT_PEPPER_FRACTION] = 0.0
    y[:, (u >= 0.5 * SALT_PEPPER_FRACTION) & (u < SALT_PEPPER_FRACTION)] = m
    return y


@dataclass(frozen=True)
class Condition:
    name: str
    description: str
    camera: Callable | None = None  # (x, rng, "camera") -> x'
    lidar: Callable | None = None


CONDITIONS: dict[str, Condition] = {}


def _register(c: Condition) -> None:
    if c.name in CONDITIONS:
        raise ConfigError(f"corruption condition {c.name!r} is registered already")
    CONDITIONS[c.name] = c


_register(Condition("clean", "both modalities as recorded"))
_KINDS: list[tuple[str, Callable, str, tuple[str, ...]]] = [
    ("off", _off, "all zeros", ("camera", "lidar")),
    ("occluded", _occluder(None), "a region zeroed, position drawn per sample", ("camera", "lidar", "both")),
    ("brightness", _brightness, "alpha blend with black, α ~ U(0, 1)", ("camera",)),
    ("contrast", _contrast, "alpha blend with the mean intensity, α ~ U(0, 1)", ("camera",)),
    ("saturation", _saturation, "alpha blend with its grayscale, α ~ U(0, 1)", ("camera",)),
    ("additive", _additive, "+ U(-A, A), A = half the max amplitude, clipped", ("camera", "lidar", "both")),
    ("multiplicative", _multiplicative, "× U(0, 1) per element", ("camera", "lidar", "both")),
    (
        "salt_pepper",
        _salt_pepper,
        f"{SALT_PEPPER_FRACTION:.0%} of the pixels set to 0 or max",
        ("camera", "lidar", "both"),
    ),
]
for _kind, _fn, _desc, _targets in _KINDS:
    for _t in _targets:
        _register(
            Condition(
                f"{_t}_{_kind}",
                f"{_t}: {_desc}",
                camera=_fn if _t in ("camera", "both") else None,
                lidar=_fn if _t in ("lidar", "both") else None,
            )
        )
for _p in CAMERA_POSITIONS:
    _register(Condition(f"camera_occluded_{_p}", f"camera: the {_p} region zeroed", camera=_occluder(_p)))
for _p in LIDAR_POSITIONS:
    _register(Condition(f"lidar_occluded_{_p}", f"lidar: the {_p} region zeroed", lidar=_occluder(_p)))

# Tables 7-8: (condition, the paper's column header)
PAPER_COLUMNS: tuple[tuple[str, str], ...] = (
    ("clean", "Both modalities"),
    ("camera_additive", "Camera additive noise"),
    ("lidar_additive", "LiDAR additive noise"),
    ("lidar_off", "Camera only"),
    ("camera_off", "LiDAR only"),
    ("camera_occluded", "Camera partially occluded"),
    ("lidar_occluded", "LiDAR partially occluded"),
)


def condition(name: str) -> Condition:
    c = CONDITIONS.get(name)
    if c is None:
        raise ConfigError(f"unknown corruption condition {name!r}; known: {', '.join(CONDITIONS)}")
    return c


def resolve(spec: str) -> list[str]:
    """``all``, ``paper`` (the seven columns of Tables 7-8) or a comma-separated list of names."""
    s = spec.strip()
    if s == "all":
        return list(CONDITIONS)
    if s == "paper":
        return [c for c, _ in PAPER_COLUMNS]
    names = [x.strip() for x in s.split(",") if x.strip()]
    if not names:
        raise ConfigError("no corruption condition given")
    for n in names:
        condition(n)
    return names


def sample_rng(seed: int, condition_name: str, index: int) -> np.random.Generator:
    return np.random.default_rng([int(seed) % (2**32), zlib.crc32(condition_name.encode()), int(index)])


def apply(
    name: str | Condition, camera: np.ndarray, lidar: np.ndarray, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """The corrupted (camera (3, H, W), lidar (1, A, R)) of one raw sample; inputs are not modified."""
    c = condition(name) if isinstance(name, str) else name
    cam = np.asarray(camera, dtype=np.float32)
    lid = np.asarray(lidar, dtype=np.float32)
    if c.camera is not None:
        cam = c.camera(cam, rng, "camera")
    if c.lidar is not None:
        lid = c.lidar(lid, rng, "lidar")
    return cam, lid
