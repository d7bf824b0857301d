"""Imitation-learning demonstration datasets: ``.npz`` shards plus a ``manifest.json``.

A shard holds the samples of one expert tour (one world), written atomically. Per-sample arrays (N rows):

============== ============ ==============================================================================
field          dtype, shape meaning
============== ============ ==============================================================================
``cloud``      f4 (N,1080,3) paper-000 LiDAR input: one VLP-16 sweep in the LiDAR frame (motion-distorted, each
                            point at its capture time), crop box then random sample to 1080 points (preset
                            ``paper000``)
``scan``       f4 (N,720)   planar scan from the same (whole) sweep: per 0.5° bin over 360° (bin ``i`` covers
                            ``[-π + i·0.5°, -π + (i+1)·0.5°)`` in the LiDAR frame), the smallest horizontal range of
                            the points with LiDAR-frame ``z`` in :data:`SCAN_Z_BAND`; no return = :data:`SCAN_RANGE_MAX`
                            (also the clip), never NaN/inf — the Pfeiffer et al. baseline's input
``target_gt``  f4 (N,3)     C_d = (X_d, Y_d, θ_d) of paper 000 eq. 2, ground-truth pose → current waypoint
``target_odom`` f4 (N,3)    the same from the wheel-odometry pose (it drifts; odom frame = world at tour start)
``cmd``        f4 (N,2)     (v, ω) the expert commanded (before the robot's limits)
``pose_gt``    f8 (N,3)     ground-truth (x, y, θ) in the world frame
``pose_odom``  f8 (N,3)     odometry (x, y, θ)
``t``          f4 (N,)      s since the tour started
``episode``    i4 (N,)      episode (tour) index of the collection
``segment``    i4 (N,)      waypoint segment: 0 = A→B, 1 = B→C, ...
``behaviour``  i1 (N,)      four-behaviour quantisation of ``cmd`` (:func:`quantise_behaviour`)
============== ============ ==============================================================================

Optional per-sample fields written by augmentation: ``aug`` (i1, index into ``augment.TRANSFORMS``) and ``merged``
(i1, 1 for a stage-2 sample whose target is the waypoint after next); by DAgger (:mod:`lidarnav.learning.dagger`):
``cmd_exec`` (f4 (N, 2), the command executed; ``cmd`` stays the expert's label). Shard-level entries:
``schema_version``, ``world_kind``, ``world_seed``, ``waypoints`` (S+1, 3: the tour's stops, world frame) and
``meta_json``.

``read_shard`` validates everything and raises :class:`~lidarnav.errors.CheckpointError` naming the file and what is
wrong; ``open_dataset`` checks every shard of a manifest (sha256, schema, shapes, dtypes from the ``.npy`` headers,
without loading the data), lists the refused ones in ``skipped`` and loads fields on demand.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import tokenize
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from lidarnav.errors import CheckpointError, ConfigError
from lidarnav.fileio import atomic_write_bytes, atomic_write_text

SCHEMA_VERSION = 1
CLOUD_POINTS = 1080
SCAN_BINS = 720
SCAN_Z_BAND = (-0.45, 0.4)  # m, LiDAR frame: 0.15 m .. 1.0 m above the floor for the p3dx's VLP-16 at 0.6 m
SCAN_RANGE_MAX = 10.0  # m
MANIFEST = "manifest.json"


def planar_scan(cloud, z_band=SCAN_Z_BAND, range_max: float = SCAN_RANGE_MAX, n_bins: int = SCAN_BINS) -> np.ndarray:
    """The ``scan`` field of a sweep (a ``PointCloud`` in the LiDAR frame): per bin over 360° the smallest
    horizontal range of the points in ``z_band``, no return = ``range_max`` (also the clip), float32. What the
    expert records and what the learned controllers compute on the sweep they drive on."""
    from lidarnav.perception.projection import scan_from_cloud

    s = scan_from_cloud(cloud, z_band, n_bins, 2 * math.pi, range_max, 0.0, 0.0)
    return np.minimum(np.where(np.isfinite(s.ranges), s.ranges, range_max), range_max).astype(np.float32)


SAMPLE_FIELDS: dict[str, tuple[np.dtype, tuple[int, ...]]] = {
    "cloud": (np.dtype(np.float32), (CLOUD_POINTS, 3)),
    "scan": (np.dtype(np.float32), (SCAN_BINS,)),
    "target_gt": (np.dtype(np.float32), (3,)),
    "target_odom": (np.dtype(np.float32), (3,)),
    "cmd": (np.dtype(np.float32), (2,)),
    "pose_gt": (np.dtype(np.float64), (3,)),
    "pose_odom": (np.dtype(np.float64), (3,)),
    "t": (np.dtype(np.float32), ()),
    "episode": (np.dtype(np.int32), ()),
    "segment": (np.dtype(np.int32), ()),
    "behaviour": (np.dtype(np.int8), ()),
}
OPTIONAL_FIELDS: dict[str, tuple[np.dtype, tuple[int, ...]]] = {
    "aug": (np.dtype(np.int8), ()),
    "merged": (np.dtype(np.int8), ()),
    "cmd_exec": (np.dtype(np.float32), (2,)),  # DAgger: the command executed (``cmd`` is the expert's label)
}
SHARD_KEYS = ("schema_version", "world_kind", "world_seed", "waypoints", "meta_json")

# ---------------------------------------------------------------------------------------------------------
# behaviours (paper 000 Fig. 10 defines four; its values are in the figure only, so ours are chosen here)
# ---------------------------------------------------------------------------------------------------------
STOP, FORWARD, TURN_LEFT, TURN_RIGHT = 0, 1, 2, 3
BEHAVIOURS = ("stop", "forward", "turn_left", "turn_right")
BEHAVIOUR_OMEGA = 0.2  # rad/s: |ω| at or above this is a turn (sign: + left, - right)
BEHAVIOUR_V = 0.05  # m/s: below this (and not turning) is a stop; reversing (recoveries) also counts as stop
# representative (v, ω) per behaviour, for training on quantised commands: index = behaviour value
BEHAVIOUR_COMMANDS = np.array([[0.0, 0.0], [0.4, 0.0], [0.2, 0.5], [0.2, -0.5]], dtype=np.float32)


def quantise_behaviour(cmd: np.ndarray, omega_turn: float = BEHAVIOUR_OMEGA, v_stop: float = BEHAVIOUR_V) -> np.ndarray:
    """(N, 2) commands -> (N,) int8: turn_left (ω ≥ omega_turn), turn_right (ω ≤ -omega_turn), else forward
    (v ≥ v_stop) or stop."""
    c = np.asarray(cmd, dtype=np.float64).reshape(-1, 2)
    out = np.full(c.shape[0], STOP, dtype=np.int8)
    out[c[:, 0] >= v_stop] = FORWARD
    out[c[:, 1] >= omega_turn] = TURN_LEFT
    out[c[:, 1] <= -omega_turn] = TURN_RIGHT
    return out


def relative_targets(poses: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Paper 000 eq. 2, vectorised: (N, 3) robot poses and (N, 3) (or (3,)) world targets -> (N, 3) C_d in the
    robot frame, θ_d wrapped to [-π, π)."""
    p = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    g = np.broadcast_to(np.asarray(targets, dtype=np.float64), p.shape)
    dx, dy = g[:, 0] - p[:, 0], g[:, 1] - p[:, 1]
    c, s = np.cos(p[:, 2]), np.sin(p[:, 2])
    out = np.empty_like(p)
    out[:, 0] = c * dx + s * dy
    out[:, 1] = -s * dx + c * dy
    out[:, 2] = (g[:, 2] - p[:, 2] + np.pi) % (2 * np.pi) - np.pi
    return out


# ---------------------------------------------------------------------------------------------------------
# shards
# ---------------------------------------------------------------------------------------------------------
def _check_fields(where: str, specs: dict[str, tuple[np.dtype, tuple[int, ...]]], present: set[str]) -> None:
    missing = [k for k in SAMPLE_FIELDS if k not in present]
    if missing:
        raise CheckpointError(f"{where}: missing per-sample field(s) {', '.join(missing)}")
    unknown = [k for k in present if k not in SAMPLE_FIELDS and k not in OPTIONAL_FIELDS and k not in SHARD_KEYS]
    if unknown:
        raise CheckpointError(f"{where}: unknown field(s) {', '.join(sorted(unknown))} (schema {SCHEMA_VERSION})")


def _check_array(where: str, name: str, dtype: np.dtype, shape: tuple[int, ...], n: int | None) -> int:
    spec_dt, spec_shape = SAMPLE_FIELDS.get(name) or OPTIONAL_FIELDS[name]
    if dtype != spec_dt:
        raise CheckpointError(f"{where}: field {name!r} has dtype {dtype}, expected {spec_dt}")
    if len(shape) != 1 + len(spec_shape) or tuple(shape[1:]) != spec_shape:
        raise CheckpointError(f"{where}: field {name!r} has shape {tuple(shape)}, expected (N, {spec_shape})")
    if n is not None and shape[0] != n:
        raise CheckpointError(f"{where}: field {name!r} has {shape[0]} rows, other fields have {n}")
    return int(shape[0])


def validate_arrays(arrays: dict[str, np.ndarray], where: str = "arrays") -> int:
    """Check per-sample arrays against the schema (names, dtypes, shapes, one N); returns N."""
    _check_fields(where, SAMPLE_FIELDS, set(arrays))
    n = None
    for k, a in arrays.items():
        a = np.asarray(a)
        n = _check_array(where, k, a.dtype, a.shape, n)
    for k in ("cloud", "scan", "target_gt", "target_odom", "cmd", "pose_gt", "pose_odom", "t"):
        if not np.isfinite(arrays[k]).all():
            raise CheckpointError(f"{where}: field {k!r} holds NaN or inf")
    return int(n or 0)


def shard_bytes(arrays: dict[str, np.ndarray], meta: dict, compress: bool = False) -> bytes:
    """The ``.npz`` bytes of a shard (validated). ``meta`` needs ``world_kind``, ``world_seed`` and ``waypoints``."""
    validate_arrays(arrays, "shard")
    for k in ("world_kind", "world_seed", "waypoints"):
        if k not in meta:
            raise CheckpointError(f"shard: meta needs {k!r}")
    wp = np.asarray(meta["waypoints"], dtype=np.float64)
    if wp.ndim != 2 or wp.shape[1] != 3 or wp.shape[0] < 2:
        raise CheckpointError(f"shard: meta 'waypoints' must be (S+1, 3) with S >= 1, got {wp.shape}")
    rest = {k: v for k, v in meta.items() if k not in ("world_kind", "world_seed", "waypoints")}
    payload = {k: np.ascontiguousarray(v) for k, v in arrays.items()}
    payload.update(
        schema_version=np.array(SCHEMA_VERSION, dtype=np.int64),
        world_kind=np.array(str(meta["world_kind"])),
        world_seed=np.array(int(meta["world_seed"]), dtype=np.int64),
        waypoints=wp,
        meta_json=np.array(json.dumps(rest, sort_keys=True)),
    )
    # our own .npz writer (np.savez stamps each member with the current time): same arrays -> same bytes
    buf = io.BytesIO()
    method = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
    with zipfile.ZipFile(buf, "w", compression=method, allowZip64=True) as zf:
        for k, v in payload.items():
            info = zipfile.ZipInfo(f"{k}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = method
            with zf.open(info, "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.asanyarray(v), allow_pickle=False)
    return buf.getvalue()


def write_shard(path, arrays: dict[str, np.ndarray], meta: dict, compress: bool = False) -> dict:
    """Validate and write a shard atomically; returns ``{"samples", "bytes", "sha256"}``."""
    data = shard_bytes(arrays, meta, compress)
    atomic_write_bytes(path, data)
    return {"samples": int(len(arrays["cmd"])), "bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()}


# the most a deflated member can expand (zlib's limit is about 1032:1)
_MAX_DEFLATE_RATIO = 1100
# what a broken zip or .npy header raises in zipfile / zlib / numpy's header parser (literal_eval of the header)
_NPZ_ERRORS = (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, ValueError, EOFError, KeyError, SyntaxError,
               NotImplementedError, RuntimeError, zlib.error, tokenize.TokenError, TypeError, OverflowError)


def _npz_members(path: Path) -> dict[str, tuple[np.dtype, tuple[int, ...]]]:
    """dtype and shape of every member of an ``.npz``, from the ``.npy`` headers (no data read).

    Each member's header claim is checked against the bytes it holds (and those against the file's size), so a
    shard that claims more than it has is refused here, before anything that size is allocated."""
    out = {}
    try:
        file_size = path.stat().st_size
        with zipfile.ZipFile(path) as zf:
            for info in zf.infolist():
                if not info.filename.endswith(".npy"):
                    raise CheckpointError(f"{path}: foreign member {info.filename!r} (not an .npy array)")
                where = f"{path}: member {info.filename!r}"
                if info.compress_size > file_size or (
                    info.file_size > _MAX_DEFLATE_RATIO * max(info.compress_size, 1)
                    if info.compress_type != zipfile.ZIP_STORED
                    else info.file_size != info.compress_size
                ):
                    raise CheckpointError(
                        f"{where}: claims {info.file_size} bytes from {info.compress_size} stored in a "
                        f"{file_size}-byte file"
                    )
                with zf.open(info) as f:
                    version = np.lib.format.read_magic(f)
                    if version == (1, 0):
                        shape, _, dtype = np.lib.format.read_array_header_1_0(f)
                    elif version == (2, 0):
                        shape, _, dtype = np.lib.format.read_array_header_2_0(f)
                    else:
                        raise CheckpointError(f"{where}: .npy format {version}")
                    header_end = f.tell()
                dtype = np.dtype(dtype)
                if not all(type(n) is int and n >= 0 for n in shape):
                    raise CheckpointError(f"{where}: shape {shape!r} is not a tuple of integers >= 0")
                claim = math.prod(shape) * dtype.itemsize
                if header_end + claim > info.file_size:
                    raise CheckpointError(
                        f"{where}: shape {tuple(shape)} {dtype} needs {claim} bytes, the member holds "
                        f"{info.file_size - header_end}"
                    )
                out[info.filename[:-4]] = (dtype, tuple(shape))
    except CheckpointError:
        raise
    except FileNotFoundError as e:
        raise CheckpointError(f"{path}: shard file not found") from e
    except _NPZ_ERRORS as e:
        raise CheckpointError(f"{path}: truncated or not an .npz shard ({type(e).__name__}: {e})") from e
    return out


def _check_members(path: Path, members: dict[str, tuple[np.dtype, tuple[int, ...]]]) -> int:
    if "schema_version" not in members:
        raise CheckpointError(f"{path}: no 'schema_version' entry: not a lidarnav demonstration shard")
    for k in SHARD_KEYS:
        if k not in members:
            raise CheckpointError(f"{path}: missing shard entry {k!r}")
    _check_fields(str(path), SAMPLE_FIELDS, set(members))
    n = None
    for k, (dt, shape) in members.items():
        if k in SHARD_KEYS:
            continue
        n = _check_array(str(path), k, dt, shape, n)
    return int(n or 0)


def _load_npz(path: Path, keys=None) -> dict[str, np.ndarray]:
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in (keys if keys is not None else z.files)}
    except FileNotFoundError as e:
        raise CheckpointError(f"{path}: shard file not found") from e
    except _NPZ_ERRORS as e:
        raise CheckpointError(f"{path}: truncated or not an .npz shard ({type(e).__name__}: {e})") from e


def _scalar(path: Path, z: dict[str, np.ndarray], key: str, kinds: str):
    a = z[key]
    if a.shape != () or a.dtype.kind not in kinds:
        raise CheckpointError(f"{path}: {key!r} must be a scalar of kind {kinds!r}, got {a.dtype} {a.shape}")
    return a[()]


def _shard_meta(path: Path, z: dict[str, np.ndarray]) -> dict:
    v = int(_scalar(path, z, "schema_version", "iu"))
    if v != SCHEMA_VERSION:
        raise CheckpointError(f"{path}: schema_version {v}, this lidarnav reads {SCHEMA_VERSION}")
    try:
        meta = json.loads(str(_scalar(path, z, "meta_json", "U")))
    except json.JSONDecodeError as e:
        raise CheckpointError(f"{path}: meta_json is not JSON ({e})") from e
    if not isinstance(meta, dict):
        raise CheckpointError(f"{path}: meta_json must hold a JSON object, got {type(meta).__name__}")
    wp = z["waypoints"]
    if wp.ndim != 2 or wp.shape[1] != 3 or wp.dtype.kind not in "fiu":
        raise CheckpointError(f"{path}: waypoints has shape {wp.shape} {wp.dtype}, expected numeric (S+1, 3)")
    world_kind = str(_scalar(path, z, "world_kind", "U"))
    world_seed = int(_scalar(path, z, "world_seed", "iu"))
    meta.update(world_kind=world_kind, world_seed=world_seed, waypoints=wp)
    return meta


def read_shard(path) -> dict:
    """All arrays of a shard, validated; shard-level values under ``"meta"`` (world_kind, world_seed, waypoints,
    and what the writer put in meta_json). Raises CheckpointError naming the file and the problem."""
    path = Path(path)
    _check_members(path, _npz_members(path))
    z = _load_npz(path)
    meta = _shard_meta(path, z)
    arrays = {k: v for k, v in z.items() if k not in SHARD_KEYS}
    validate_arrays(arrays, str(path))
    return {**arrays, "meta": meta}


def file_sha256(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


# ---------------------------------------------------------------------------------------------------------
# manifest
# ---------------------------------------------------------------------------------------------------------
class ShardEntry(BaseModel):
    model_config = ConfigDict(extra="forbid")
    file: str  # relative to the dataset directory
    kind: str
    seed: int
    split: str = "train"
    episode: int = 0
    samples: int = Field(ge=0)
    bytes: int = Field(ge=0)
    sha256: str
    info: dict = Field(default_factory=dict)  # legs completed, failure, wall time, ...


class Manifest(BaseModel):
    """``manifest.json``: what was collected (worlds, seeds), how (config), and every shard with its sample count
    and sha256. ``counts`` is derived from ``shards`` on every save."""

    model_config = ConfigDict(extra="forbid")
    schema_version: int = SCHEMA_VERSION
    kind: str = "demonstrations"  # or "augmented"
    config: dict = Field(default_factory=dict)
    worlds: list[dict] = Field(default_factory=list)  # planned tasks: {"kind", "seed", "split", "episode"}
    shards: list[ShardEntry] = Field(default_factory=list)
    counts: dict = Field(default_factory=dict)

    def entry(self, file: str) -> ShardEntry | None:
        return next((s for s in self.shards if s.file == file), None)

    def upsert(self, entry: ShardEntry) -> None:
        self.shards = [s for s in self.shards if s.file != entry.file] + [entry]
        self.shards.sort(key=lambda s: (s.episode, s.file))

    def recount(self) -> None:
        per_kind: dict[str, int] = {}
        per_split: dict[str, int] = {}
        for s in self.shards:
            per_kind[s.kind] = per_kind.get(s.kind, 0) + s.samples
            per_split[s.split] = per_split.get(s.split, 0) + s.samples
        self.counts = {
            "shards": len(self.shards),
            "samples": sum(s.samples for s in self.shards),
            "bytes": sum(s.bytes for s in self.shards),
            "per_kind": per_kind,
            "per_split": per_split,
        }

    def save(self, directory) -> Path:
        self.recount()
        return atomic_write_text(Path(directory) / MANIFEST, self.model_dump_json(indent=1))

    @classmethod
    def load(cls, directory) -> Manifest:
        path = Path(directory) / MANIFEST
        try:
            raw = json.loads(path.read_text())
        except FileNotFoundError as e:
            raise CheckpointError(f"{path}: no manifest (not a dataset directory?)") from e
        except (OSError, json.JSONDecodeError) as e:
            raise CheckpointError(f"{path}: unreadable manifest ({e})") from e
        if isinstance(raw, dict) and raw.get("schema_version") != SCHEMA_VERSION:
            raise CheckpointError(f"{path}: schema_version {raw.get('schema_version')!r}, expected {SCHEMA_VERSION}")
        try:
            return cls.model_validate(raw)
        except ValidationError as e:
            first = e.errors()[0]
            where = ".".join(str(p) for p in first["loc"])
            raise CheckpointError(f"{path}: field {where}: {first['msg']}") from e


# ---------------------------------------------------------------------------------------------------------
# the dataset
# ---------------------------------------------------------------------------------------------------------
@dataclass
class ILDataset:
    """The accepted shards of a dataset directory. ``arrays(fields)`` loads and concatenates fields (in manifest
    order); ``skipped`` lists ``(file, reason)`` for every shard refused."""

    root: Path
    manifest: Manifest
    shards: list[ShardEntry]
    skipped: list[tuple[str, str]] = field(default_factory=list)

    def __len__(self) -> int:
        return sum(s.samples for s in self.shards)

    @property
    def fields(self) -> list[str]:
        return list(SAMPLE_FIELDS)

    def arrays(self, fields=None, out: dict[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
        """The ``fields`` of every shard, in manifest order, each one array of ``len(self)`` samples. Each field is
        allocated once and filled shard by shard (no per-shard copies held beside the whole); ``out`` may give,
        per field, an array (or a view, e.g. the first columns of a wider input) to fill instead."""
        fields = list(SAMPLE_FIELDS) if fields is None else list(fields)
        for f in fields:
            if f not in SAMPLE_FIELDS and f not in OPTIONAL_FIELDS:
                raise CheckpointError(f"{self.root}: unknown field {f!r}; fields: {', '.join(SAMPLE_FIELDS)}")
        res = _allocate(fields, len(self), out, str(self.root))
        o = 0
        for s in self.shards:
            path = self.root / s.file
            z = _load_npz(path, [f for f in fields if f in SAMPLE_FIELDS or self._has(path, f)])
            n = s.samples
            for f in fields:
                if f not in z:  # optional field absent in an un-augmented shard: identity / not merged
                    res[f][o : o + n] = 0
                elif len(z[f]) != n:
                    raise CheckpointError(f"{path}: field {f!r} has {len(z[f])} samples, the manifest says {n}")
                else:
                    res[f][o : o + n] = z[f]
            o += n
        return res

    def _has(self, path: Path, f: str) -> bool:
        try:
            with zipfile.ZipFile(path) as zf:
                return f"{f}.npy" in zf.namelist()
        except (zipfile.BadZipFile, OSError) as e:
            raise CheckpointError(f"{path}: truncated or not an .npz shard ({e})") from e

    def waypoints(self) -> dict[str, np.ndarray]:
        return {s.file: _load_npz(self.root / s.file, ["waypoints"])["waypoints"] for s in self.shards}


def open_dataset(directory, split: str | None = None, verify: bool = True) -> ILDataset:
    """Open a dataset directory through its manifest. Each shard (of ``split``, when given) is checked — file
    present, sha256 as recorded (``verify``), schema version, fields, shapes and dtypes, sample count — and
    refused into ``skipped`` with the reason otherwise; a ``.npz`` beside the manifest that it does not list is
    skipped too ("not in manifest")."""
    root = Path(directory)
    man = Manifest.load(root)
    ok: list[ShardEntry] = []
    skipped: list[tuple[str, str]] = []
    for s in man.shards:
        if split is not None and s.split != split:
            continue
        path = root / s.file
        try:
            if not path.is_file():
                raise CheckpointError(f"{path}: listed in the manifest but missing")
            if verify and file_sha256(path) != s.sha256:
                raise CheckpointError(f"{path}: sha256 differs from the manifest (modified or partly written)")
            n = _check_members(path, _npz_members(path))
            ver = int(_scalar(path, _load_npz(path, ["schema_version"]), "schema_version", "iu"))
            if ver != SCHEMA_VERSION:
                raise CheckpointError(f"{path}: schema_version {ver}, this lidarnav reads {SCHEMA_VERSION}")
            if n != s.samples:
                raise CheckpointError(f"{path}: {n} samples, the manifest says {s.samples}")
        except CheckpointError as e:
            skipped.append((s.file, str(e)))
            continue
        ok.append(s)
    listed = {s.file for s in man.shards}
    for p in sorted(root.glob("*.npz")):
        if p.name not in listed:
            skipped.append((p.name, f"{p}: not in manifest (an interrupted or foreign shard)"))
    return ILDataset(root, man, ok, skipped)


class DatasetUnion:
    """Several dataset directories read as one (expert tours + DAgger rounds): fields concatenated in the order
    given, ``episode`` renumbered so that episodes of different directories never share an id (the validation
    split is by episode). ``manifest`` is the list of the parts' manifests (what the training fingerprint
    hashes); ``skipped`` joins the parts' refused shards, prefixed with their directory."""

    def __init__(self, parts: list[ILDataset]) -> None:
        if not parts:
            raise CheckpointError("a dataset union needs at least one dataset directory")
        self.parts = list(parts)
        self.root = self.parts[0].root
        self.manifest = [p.manifest.model_dump(mode="json") for p in self.parts]
        self.skipped = [(f"{p.root}/{f}", why) for p in self.parts for f, why in p.skipped]

    def __len__(self) -> int:
        return sum(len(p) for p in self.parts)

    @property
    def fields(self) -> list[str]:
        return list(SAMPLE_FIELDS)

    def arrays(self, fields=None, out: dict[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
        """As :meth:`ILDataset.arrays`, the parts one after another, each filling its slice of one allocation."""
        fields = list(SAMPLE_FIELDS) if fields is None else list(fields)
        res = _allocate(fields, len(self), out, "dataset union")
        o, offset = 0, 0
        for p in self.parts:
            n = len(p)
            p.arrays(fields, out={f: res[f][o : o + n] for f in fields})
            if "episode" in fields and n:
                ep = res["episode"][o : o + n]
                top = int(ep.max()) + 1
                ep += offset
                offset += top
            o += n
        return res


def _allocate(fields, n: int, out: dict[str, np.ndarray] | None, where: str) -> dict[str, np.ndarray]:
    """An (n, *shape) array of each field's dtype, or the caller's ``out`` array after checking its shape and dtype."""
    res = {}
    for f in fields:
        dt, shape = SAMPLE_FIELDS.get(f) or OPTIONAL_FIELDS[f]
        a = (out or {}).get(f)
        if a is None:
            a = np.empty((n, *shape), dt)
        elif a.shape != (n, *shape) or a.dtype != dt:
            raise ConfigError(f"{where}: out[{f!r}] is {a.dtype}{a.shape}, the field needs {dt}{(n, *shape)}")
        res[f] = a
    return res


def open_datasets(directories, split: str | None = None, verify: bool = True) -> ILDataset | DatasetUnion:
    """One directory: :func:`open_dataset`; several (a list): their :class:`DatasetUnion`."""
    if isinstance(directories, str | Path):
        return open_dataset(directories, split, verify)
    return DatasetUnion([open_dataset(d, split, verify) for d in directories])


def describe(ds: ILDataset) -> dict:
    """Summary for ``lidarnav dataset info``: counts per kind/segment/behaviour, command ranges, target distances."""
    a = ds.arrays(["cmd", "target_gt", "target_odom", "behaviour", "segment"]) if len(ds) else None
    out = {
        "root": str(ds.root),
        "kind": ds.manifest.kind,
        "shards": len(ds.shards),
        "samples": len(ds),
        "skipped": [{"file": f, "reason": r} for f, r in ds.skipped],
        "per_kind": {},
    }
    for s in ds.shards:
        out["per_kind"][s.kind] = out["per_kind"].get(s.kind, 0) + s.samples
    if a is not None:
        b = np.bincount(a["behaviour"].astype(np.int64) % 4, minlength=4)
        out["behaviour"] = {BEHAVIOURS[i]: int(b[i]) for i in range(4)}
        out["v_mean"] = round(float(a["cmd"][:, 0].mean()), 4)
        out["omega_abs_mean"] = round(float(np.abs(a["cmd"][:, 1]).mean()), 4)
        d = np.hypot(a["target_gt"][:, 0], a["target_gt"][:, 1])
        out["target_dist_mean_m"] = round(float(d.mean()), 3)
        drift = np.hypot(*(a["target_gt"][:, :2] - a["target_odom"][:, :2]).T)
        out["odom_target_error_mean_m"] = round(float(drift.mean()), 4)
        out["odom_target_error_max_m"] = round(float(drift.max()), 4) if len(drift) else math.nan
    return out


def synthetic_tour(
    n_samples: int = 60, n_segments: int = 6, seed: int = 0, closed: bool = True, episode: int = 0
) -> tuple[dict[str, np.ndarray], dict]:
    """A schema-valid tour without a simulator (for tests of datasets, augmentation and trainers): stops on a
    circle, the robot on straight lines between them, random clouds and scans, commands from the heading error.
    ``closed=False`` drops the last segment (a tour that stopped early)."""
    rng = np.random.default_rng(seed)
    ang = np.linspace(0, 2 * np.pi, n_segments, endpoint=False)
    wp = np.column_stack([5 * np.cos(ang), 5 * np.sin(ang)])
    p = np.vstack([wp, wp[:1]])
    prev = np.vstack([wp[-1:], wp])
    stops = np.column_stack([p, np.arctan2(p[:, 1] - prev[:, 1], p[:, 0] - prev[:, 0])])
    seg = np.minimum((np.arange(n_samples) * n_segments) // max(n_samples, 1), n_segments - 1).astype(np.int32)
    if not closed:
        seg = np.minimum(seg, n_segments - 2)
    frac = rng.uniform(0, 1, n_samples)
    xy = stops[seg, :2] + frac[:, None] * (stops[seg + 1, :2] - stops[seg, :2])
    th = stops[seg + 1, 2] + rng.normal(0, 0.3, n_samples)
    pose_gt = np.column_stack([xy, th])
    pose_odom = pose_gt + rng.normal(0, 0.05, pose_gt.shape)
    tgt = stops[seg + 1]
    target_gt = relative_targets(pose_gt, tgt)
    cmd = np.column_stack(
        [rng.uniform(0, 0.5, n_samples), np.clip(np.arctan2(target_gt[:, 1], target_gt[:, 0]), -1, 1)]
    )
    arrays = {
        "cloud": rng.uniform(-5, 5, (n_samples, CLOUD_POINTS, 3)).astype(np.float32),
        "scan": rng.uniform(0.3, SCAN_RANGE_MAX, (n_samples, SCAN_BINS)).astype(np.float32),
        "target_gt": target_gt.astype(np.float32),
        "target_odom": relative_targets(pose_odom, tgt).astype(np.float32),
        "cmd": cmd.astype(np.float32),
        "pose_gt": pose_gt,
        "pose_odom": pose_odom,
        "t": (np.arange(n_samples) * 0.1).astype(np.float32),
        "episode": np.full(n_samples, episode, np.int32),
        "segment": seg,
        "behaviour": quantise_behaviour(cmd),
    }
    legs_ok = n_segments if closed else n_segments - 1
    meta = {
        "world_kind": "synthetic",
        "world_seed": int(seed),
        "waypoints": stops,
        "closed": closed,
        "legs_ok": legs_ok,
        "episode": episode,
    }
    return arrays, meta
