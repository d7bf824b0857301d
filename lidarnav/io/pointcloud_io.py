"""Read and write point clouds: PCD v0.7, PLY, KITTI Velodyne ``.bin`` and numpy ``.npy``.

:func:`read_cloud` and :func:`write_cloud` choose the format from the file suffix (case-insensitive).

* **PCD** (``.pcd``): DATA ``ascii``, ``binary`` or ``binary_compressed`` (LZF, fields stored one after
  another). TYPE ``F`` (SIZE 2/4/8), ``U`` and ``I`` (SIZE 1/2/4/8); a field with COUNT > 1 becomes an
  ``(N, COUNT)`` array; padding fields named ``_`` are skipped. Organised clouds (HEIGHT > 1) are read
  row by row into a flat cloud.
* **PLY** (``.ply``): ``ascii``, ``binary_little_endian``, ``binary_big_endian``; the scalar properties of
  the ``vertex`` element (``float``- or ``float32``-style type names); other elements (faces, ...) are
  skipped but still checked for truncation.
* **KITTI** (``.bin``): float32 records ``(x, y, z, reflectance)``; reflectance becomes ``intensity``.
* **npy** (``.npy``): an ``(N, 3)`` array, an ``(N, >=4)`` array whose 4th column is ``intensity``
  (further columns are dropped), or a structured array with ``x``, ``y``, ``z`` fields (others become
  fields). :func:`write_cloud` writes the structured form, which keeps every field exactly.

``x``, ``y``, ``z`` always become :attr:`PointCloud.xyz` (float32, so float64 coordinates lose precision);
every other column becomes a field and keeps its dtype (in native byte order). ``frame`` and ``stamp`` are
not stored. PCD ascii writes float32 fields named ``rgb``/``rgba`` as the integer of their packed bits, as
PCL does, and reads them back either way.

Every problem with a file raises :class:`~lidarnav.errors.CloudFileError` naming the file and the header
field or the byte offset; every write is atomic (:func:`~lidarnav.fileio.atomic_write_bytes`).

The LZF codec (:func:`lzf_compress`, :func:`lzf_decompress`) follows the liblzf stream format: a control
byte ``c < 32`` starts a literal run of ``c + 1`` bytes; otherwise ``c >> 5`` is the match length - 2
(7 means "add the next byte"), and the low 5 bits of ``c`` with the next byte give the distance - 1 of a
back reference into the output (at most 8192 back, at most 264 bytes long).
"""

from __future__ import annotations

import io
import math
import struct
import warnings
from pathlib import Path

import numba as nb
import numpy as np

from lidarnav.errors import CloudFileError, LidarnavError
from lidarnav.fileio import atomic_write_bytes
from lidarnav.pointcloud import PointCloud

__all__ = [
    "PCD_FORMATS",
    "PLY_FORMATS",
    "SUFFIXES",
    "LZFError",
    "lzf_compress",
    "lzf_decompress",
    "read_cloud",
    "write_cloud",
    "read_pcd",
    "write_pcd",
    "read_ply",
    "write_ply",
    "read_kitti_bin",
    "write_kitti_bin",
    "read_npy",
    "write_npy",
]

PCD_FORMATS = ("ascii", "binary", "binary_compressed")
PLY_FORMATS = ("ascii", "binary_little_endian", "binary_big_endian")
SUFFIXES = (".pcd", ".ply", ".bin", ".npy")

_XYZ = ("x", "y", "z")


# ---------------------------------------------------------------------------------------------------------------------
# dispatch


def read_cloud(path) -> PointCloud:
    """Read a point cloud; the format comes from the suffix (``.pcd``, ``.ply``, ``.bin``, ``.npy``)."""
    reader = {".pcd": read_pcd, ".ply": read_ply, ".bin": read_kitti_bin, ".npy": read_npy}.get(_suffix(path))
    if reader is None:
        raise CloudFileError(path, "suffix", _unknown_suffix(path))
    return reader(path)


def write_cloud(path, cloud: PointCloud, *, format: str | None = None) -> Path:
    """Write ``cloud`` atomically; the format comes from the suffix.

    ``format`` picks the encoding: for PCD ``"ascii"``, ``"binary"`` (default) or ``"binary_compressed"``;
    for PLY ``"ascii"``, ``"binary_little_endian"`` (default) or ``"binary_big_endian"``; ``.bin`` and
    ``.npy`` take none.
    """
    suffix = _suffix(path)
    if suffix == ".pcd":
        return write_pcd(path, cloud, format=format or "binary")
    if suffix == ".ply":
        return write_ply(path, cloud, format=format or "binary_little_endian")
    if suffix in (".bin", ".npy"):
        if format is not None:
            raise CloudFileError(path, "format", f"{suffix} files have a single encoding; got format={format!r}")
        return write_kitti_bin(path, cloud) if suffix == ".bin" else write_npy(path, cloud)
    raise CloudFileError(path, "suffix", _unknown_suffix(path))


def _unknown_suffix(path) -> str:
    return f"unknown point cloud format {Path(path).suffix!r}; expected {', '.join(SUFFIXES)}"


def _suffix(path) -> str:
    return Path(path).suffix.lower()


def _read_bytes(path) -> bytes:
    p = Path(path)
    try:
        return p.read_bytes()
    except FileNotFoundError:
        raise CloudFileError(p, "file", "no such file") from None
    except IsADirectoryError:
        raise CloudFileError(p, "file", "is a directory, not a point cloud file") from None
    except OSError as e:
        raise CloudFileError(p, "file", f"cannot read: {e.strerror or e}") from None


def _native(a: np.ndarray) -> np.ndarray:
    """A C-contiguous copy in native byte order (never a view of the file buffer)."""
    return np.array(a, dtype=a.dtype.newbyteorder("="), order="C", copy=True)


def _cloud_from_columns(path, columns: dict[str, np.ndarray], n: int, where: str) -> PointCloud:
    missing = [c for c in _XYZ if c not in columns]
    if missing:
        raise CloudFileError(path, where, f"no {', '.join(missing)} column (found {', '.join(columns) or 'none'})")
    xyz = np.empty((n, 3), dtype=np.float32)
    for i, c in enumerate(_XYZ):
        col = columns[c]
        if col.ndim != 1:
            raise CloudFileError(path, where, f"coordinate {c!r} must be a scalar column, got shape {col.shape}")
        if col.dtype.kind not in "biuf":
            raise CloudFileError(path, where, f"coordinate {c!r} must be numeric, got dtype {col.dtype}")
        with np.errstate(over="ignore", invalid="ignore"):  # float64 beyond float32 range becomes inf
            xyz[:, i] = col
    fields = {k: _native(v) for k, v in columns.items() if k not in _XYZ}
    return PointCloud(xyz, fields)


def _check_field_name(path, name, *, forbidden=()) -> None:
    if not isinstance(name, str) or not name or any(ch.isspace() for ch in name) or not name.isascii():
        raise CloudFileError(path, f"field {name!r}", "a field name must be non-empty ASCII without spaces")
    if name in _XYZ or name in forbidden:
        raise CloudFileError(path, f"field {name!r}", "this name is reserved in this format")


def _write_columns(path, cloud: PointCloud, *, max_ndim: int) -> list[tuple[str, np.ndarray]]:
    """``[(name, (N,) or (N, c) array)]`` for x, y, z and every field; bool becomes uint8."""
    if not isinstance(cloud, PointCloud):
        raise TypeError(f"expected a PointCloud, got {type(cloud).__name__}")
    cols = [(c, cloud.xyz[:, i]) for i, c in enumerate(_XYZ)]
    for name, arr in cloud.fields.items():
        arr = np.asarray(arr)
        if arr.dtype == np.bool_:
            arr = arr.astype(np.uint8)
        if arr.ndim > max_ndim or (arr.ndim == 2 and arr.shape[1] == 0):
            raise CloudFileError(path, f"field {name!r}", f"shape {arr.shape} cannot be stored in this format")
        cols.append((name, arr))
    return cols


# ---------------------------------------------------------------------------------------------------------------------
# ASCII tables (PCD ascii data, PLY ascii vertices)


@nb.njit(cache=True, nogil=True)
def _skip_text_lines(a, pos, n):  # pragma: no cover - compiled
    """Position after ``n`` non-blank lines starting at ``pos``, and how many were found."""
    size = a.size
    found = 0
    content = False
    while pos < size and found < n:
        c = a[pos]
        if c == 10:
            if content:
                found += 1
            content = False
        elif c != 32 and (c < 9 or c > 13):  # what bytes.split() treats as whitespace
            content = True
        pos += 1
    if content and found < n:
        found += 1
    return pos, found


def _iter_text_lines(buf: bytes, start: int, end: int):
    """``(byte offset, line)`` for every non-blank line of ``buf[start:end]`` (slow path, errors only)."""
    pos = start
    while pos < end:
        nl = buf.find(b"\n", pos, end)
        stop = end if nl < 0 else nl
        line = buf[pos:stop]
        if line.strip():
            yield pos, line
        pos = stop + 1


def _parse_ascii_table(path, buf: bytes, start: int, end: int, nrows: int, spec, what: str):
    """Parse ``nrows`` whitespace-separated rows of ``buf[start:end]``.

    ``spec`` is ``[(name, dtype, count, packed_rgb)]``; returns ``{name: (nrows,) or (nrows, count) array}``.
    """
    width = sum(s[2] for s in spec)
    tokens = buf[start:end].split()
    if len(tokens) != nrows * width:
        _ascii_shape_error(path, buf, start, end, nrows, width, what)
    table = np.array(tokens, dtype=np.bytes_).reshape(nrows, width)
    out = {}
    col = 0
    for name, dtype, count, packed in spec:
        block = table[:, col : col + count]
        try:
            vals = _parse_tokens(block, dtype, packed)
        except _BAD_TOKEN:
            _ascii_value_error(path, buf, start, end, block, col, dtype, name, what)
        out[name] = vals.reshape(nrows) if count == 1 else vals
        col += count
    return out


_BAD_TOKEN = (ValueError, OverflowError, FloatingPointError)


def _parse_tokens(block: np.ndarray, dtype: np.dtype, packed: bool) -> np.ndarray:
    """Bytes tokens to ``dtype``; a finite value too large for a float type is an error, not inf."""
    with np.errstate(over="raise", invalid="raise"):
        if packed:
            try:
                return block.astype(np.uint32).view(np.float32)
            except _BAD_TOKEN:
                pass
        return block.astype(dtype)


def _ascii_shape_error(path, buf, start, end, nrows, width, what):
    row = 0
    for off, line in _iter_text_lines(buf, start, end):
        n = len(line.split())
        if row >= nrows:
            raise CloudFileError(path, f"byte offset {off}", f"more {what} rows than the header declares ({nrows})")
        if n != width:
            raise CloudFileError(path, f"byte offset {off}", f"{what} row {row} has {n} values, expected {width}")
        row += 1
    raise CloudFileError(
        path,
        f"byte offset {end}",
        f"truncated {what} data: expected {nrows} rows x {width} values = {nrows * width} values from byte offset "
        f"{start}, found {row} rows",
    )


def _ascii_value_error(path, buf, start, end, block, col, dtype, name, what):
    bad_row, bad_tok = 0, b"?"
    for r in range(block.shape[0]):
        for tok in block[r]:
            try:
                _parse_tokens(np.array([tok]), dtype, False)
            except _BAD_TOKEN:
                bad_row, bad_tok = r, tok
                break
        else:
            continue
        break
    off = start
    for row, (o, _line) in enumerate(_iter_text_lines(buf, start, end)):
        if row == bad_row:
            off = o
            break
    raise CloudFileError(
        path,
        f"byte offset {off}",
        f"{what} row {bad_row}, value {col + 1}: {bad_tok.decode('ascii', 'replace')!r} is not a valid "
        f"{np.dtype(dtype).name} (or is out of its range) for {name!r}",
    )


def _format_ascii_rows(cols: list[tuple[str, np.ndarray]], *, packed_rgb: bool) -> str:
    """One line per point, columns separated by spaces; floats written so that they read back exactly."""
    fmts, lists = [], []
    for name, arr in cols:
        a2 = arr if arr.ndim == 2 else arr.reshape(arr.shape[0], 1)
        kind, size = arr.dtype.kind, arr.dtype.itemsize
        if packed_rgb and name in ("rgb", "rgba") and arr.dtype == np.float32:
            a2, fmt = a2.view(np.uint32), "%d"
        elif kind == "f":
            fmt = {2: "%.5g", 4: "%.9g"}.get(size, "%.17g")
        else:
            fmt = "%d"
        for j in range(a2.shape[1]):
            fmts.append(fmt)
            lists.append(a2[:, j].tolist())
    row = " ".join(fmts)
    return "".join(row % r + "\n" for r in zip(*lists, strict=True))


# ---------------------------------------------------------------------------------------------------------------------
# LZF


class LZFError(LidarnavError, ValueError):
    """LZF data is corrupt; ``offset`` is the byte of the compressed data where decoding failed."""

    def __init__(self, offset: int, reason: str) -> None:
        self.offset = offset
        self.reason = reason
        super().__init__(f"LZF data byte {offset}: {reason}")


_LZF_ERRORS = {
    1: "the input ends inside a literal run",
    2: "the input ends inside a back reference",
    3: "the output would exceed the declared uncompressed size",
    4: "a back reference points before the start of the output",
}


@nb.njit(cache=True, nogil=True)
def _lzf_decode(src, out):  # pragma: no cover - compiled
    n_in = src.size
    n_out = out.size
    ip = 0
    op = 0
    while ip < n_in:
        start = ip
        ctrl = np.int64(src[ip])
        ip += 1
        if ctrl < 32:
            run = ctrl + 1
            if ip + run > n_in:
                return 1, start, op
            if op + run > n_out:
                return 3, start, op
            for k in range(run):
                out[op + k] = src[ip + k]
            ip += run
            op += run
        else:
            length = ctrl >> 5
            if length == 7:
                if ip >= n_in:
                    return 2, start, op
                length += np.int64(src[ip])
                ip += 1
            if ip >= n_in:
                return 2, start, op
            ref = op - (((ctrl & 0x1F) << 8) + np.int64(src[ip]) + 1)
            ip += 1
            length += 2
            if ref < 0:
                return 4, start, op
            if op + length > n_out:
                return 3, start, op
            for k in range(length):  # byte by byte: the source may overlap what is being written
                out[op + k] = out[ref + k]
            op += length
    return 0, ip, op


@nb.njit(cache=True, nogil=True)
def _lzf_literals(src, start, end, out, op):  # pragma: no cover - compiled
    while start < end:
        run = min(32, end - start)
        out[op] = run - 1
        op += 1
        for k in range(run):
            out[op + k] = src[start + k]
        op += run
        start += run
    return op


@nb.njit(cache=True, nogil=True)
def _lzf_hash(src, i, shift):  # pragma: no cover - compiled
    v = (np.int64(src[i]) << 16) | (np.int64(src[i + 1]) << 8) | np.int64(src[i + 2])
    return ((v * 2654435761) & 0xFFFFFFFF) >> shift


@nb.njit(cache=True, nogil=True)
def _lzf_encode(src, out):  # pragma: no cover - compiled
    """Greedy LZF: remember the last position of every 3-byte hash, take the longest match there."""
    hlog = 15
    shift = 32 - hlog
    table = np.full(1 << hlog, -1, np.int64)
    n = src.size
    ip = 0
    lit = 0
    op = 0
    while ip + 2 < n:
        h = _lzf_hash(src, ip, shift)
        ref = table[h]
        table[h] = ip
        if (
            ref >= 0
            and ip - ref <= 8192
            and src[ref] == src[ip]
            and src[ref + 1] == src[ip + 1]
            and src[ref + 2] == src[ip + 2]
        ):
            limit = min(264, n - ip)
            length = 3
            while length < limit and src[ref + length] == src[ip + length]:
                length += 1
            op = _lzf_literals(src, lit, ip, out, op)
            dist = ip - ref - 1
            code = length - 2
            if code < 7:
                out[op] = (code << 5) | (dist >> 8)
                op += 1
            else:
                out[op] = (7 << 5) | (dist >> 8)
                out[op + 1] = code - 7
                op += 2
            out[op] = dist & 0xFF
            op += 1
            end = ip + length
            k = ip + 1
            while k < end and k + 2 < n:
                table[_lzf_hash(src, k, shift)] = k
                k += 1
            ip = end
            lit = ip
        else:
            ip += 1
    return _lzf_literals(src, lit, n, out, op)


def _as_u8(data) -> np.ndarray:
    if isinstance(data, np.ndarray):
        return np.ascontiguousarray(data).reshape(-1).view(np.uint8)
    return np.frombuffer(data, dtype=np.uint8)


def _lzf_compress_array(src: np.ndarray) -> np.ndarray:
    out = np.empty(src.size + src.size // 32 + 16, dtype=np.uint8)
    return out[: _lzf_encode(src, out)]


def _lzf_decompress_array(src: np.ndarray, size: int) -> np.ndarray:
    out = np.empty(size, dtype=np.uint8)
    status, pos, op = _lzf_decode(src, out)
    if status:
        raise LZFError(int(pos), _LZF_ERRORS[int(status)])
    if op != size:
        raise LZFError(src.size, f"decompressed to {op} bytes, expected {size}")
    return out


def lzf_compress(data) -> bytes:
    """LZF-compress ``data`` (bytes-like or a numpy array's raw bytes). Never longer than ``n + n // 32 + 1``."""
    return _lzf_compress_array(_as_u8(data)).tobytes()


def lzf_decompress(data, size: int) -> bytes:
    """Decompress LZF ``data`` that must expand to exactly ``size`` bytes; :class:`LZFError` otherwise."""
    if size < 0:
        raise ValueError(f"size must be >= 0, got {size}")
    return _lzf_decompress_array(_as_u8(data), int(size)).tobytes()


# ---------------------------------------------------------------------------------------------------------------------
# PCD

_PCD_KEYS = ("VERSION", "FIELDS", "SIZE", "TYPE", "COUNT", "WIDTH", "HEIGHT", "VIEWPOINT", "POINTS", "DATA")
_PCD_VERSIONS = ("0.7", ".7", "0.6", ".6", "0.5", ".5")
_PCD_TYPES = {
    ("F", 2): "f2",
    ("F", 4): "f4",
    ("F", 8): "f8",
    **{(t, s): f"{t.lower()}{s}" for t in "UI" for s in (1, 2, 4, 8)},
}


_PCD_MAX_POINT_SIZE = 2**31 - 1  # numpy's limit on a structured dtype's size
_LZF_MAX_RATIO = 88  # a 3-byte back reference expands to at most 264 bytes


def _pcd_int(path, key, token, *, minimum=0) -> int:
    try:
        v = int(token)
    except ValueError:
        raise CloudFileError(path, key, f"expected an integer, got {token!r}") from None
    if v < minimum:
        raise CloudFileError(path, key, f"expected an integer >= {minimum}, got {v}")
    return v


def _pcd_header(path, buf: bytes) -> dict:
    """Parse the header; returns the validated values and ``offset`` (first byte of the data)."""
    raw: dict[str, list[str]] = {}
    pos, n = 0, len(buf)
    while "DATA" not in raw:
        if pos >= n:
            raise CloudFileError(path, "DATA", f"the header ends at byte offset {n} without a DATA line")
        nl = buf.find(b"\n", pos)
        stop = n if nl < 0 else nl
        line_start, chunk, pos = pos, buf[pos:stop], stop + 1 if nl >= 0 else n
        try:
            line = chunk.decode("ascii").strip()
        except UnicodeDecodeError as e:
            where = f"byte offset {line_start + e.start}"
            raise CloudFileError(path, where, "non-ASCII byte in the PCD header") from None
        if not line or line.startswith("#"):
            continue
        key, *args = line.split()
        if key not in _PCD_KEYS:
            raise CloudFileError(path, key, f"unknown PCD header field at byte offset {line_start}")
        if key in raw:
            raise CloudFileError(path, key, f"given twice (again at byte offset {line_start})")
        raw[key] = args
    hdr: dict = {"offset": pos}

    version = raw.get("VERSION", ["0.7"])
    if len(version) != 1 or version[0] not in _PCD_VERSIONS:
        raise CloudFileError(path, "VERSION", f"unsupported version {' '.join(version)!r} (expected 0.7)")
    for key in ("FIELDS", "SIZE", "TYPE", "WIDTH"):
        if key not in raw:
            raise CloudFileError(path, key, "missing from the header")
    names = raw["FIELDS"]
    if not names:
        raise CloudFileError(path, "FIELDS", "no field names")
    nf = len(names)
    real = [f for f in names if f != "_"]
    dup = sorted({f for f in real if real.count(f) > 1})
    if dup:
        raise CloudFileError(path, "FIELDS", f"duplicate field names {dup}")
    counts = raw.get("COUNT", ["1"] * nf)
    for key, vals in (("SIZE", raw["SIZE"]), ("TYPE", raw["TYPE"]), ("COUNT", counts)):
        if len(vals) != nf:
            raise CloudFileError(path, key, f"{len(vals)} values for {nf} FIELDS ({' '.join(names)})")
    sizes = [_pcd_int(path, "SIZE", s, minimum=1) for s in raw["SIZE"]]
    counts = [_pcd_int(path, "COUNT", c, minimum=1) for c in counts]
    codes = []
    for name, t, s in zip(names, raw["TYPE"], sizes, strict=True):
        if t not in ("F", "U", "I"):
            raise CloudFileError(path, "TYPE", f"field {name!r} has unknown TYPE {t!r} (expected F, U or I)")
        code = _PCD_TYPES.get((t, s))
        if code is None:
            raise CloudFileError(path, "TYPE", f"field {name!r}: TYPE {t} with SIZE {s} is not a supported type")
        codes.append(code)
    point_size = sum(s * c for s, c in zip(sizes, counts, strict=True))
    if point_size > _PCD_MAX_POINT_SIZE:
        raise CloudFileError(
            path, "COUNT", f"a point of SIZE x COUNT = {point_size} bytes is beyond {_PCD_MAX_POINT_SIZE} bytes"
        )
    for c in _XYZ:
        if c not in names:
            raise CloudFileError(path, "FIELDS", f"no {c!r} field ({' '.join(names)})")
        if counts[names.index(c)] != 1:
            raise CloudFileError(path, "COUNT", f"coordinate {c!r} must have COUNT 1")
    for key in ("WIDTH", "HEIGHT", "POINTS"):
        if key in raw and len(raw[key]) != 1:
            raise CloudFileError(path, key, f"expected one integer, got {' '.join(raw[key])!r}")
    width = _pcd_int(path, "WIDTH", raw["WIDTH"][0])
    height = _pcd_int(path, "HEIGHT", raw.get("HEIGHT", ["1"])[0])
    points = width * height
    if "POINTS" in raw:
        p = _pcd_int(path, "POINTS", raw["POINTS"][0])
        if p != points:
            raise CloudFileError(path, "POINTS", f"POINTS {p} differs from WIDTH x HEIGHT = {width} x {height}")
    if "VIEWPOINT" in raw:
        vp = raw["VIEWPOINT"]
        try:
            ok = len(vp) == 7 and all(np.isfinite(float(v)) for v in vp)
        except ValueError:
            ok = False
        if not ok:
            raise CloudFileError(path, "VIEWPOINT", f"expected 7 numbers (tx ty tz qw qx qy qz), got {' '.join(vp)!r}")
    data = raw["DATA"]
    if len(data) != 1 or data[0].lower() not in PCD_FORMATS:
        raise CloudFileError(path, "DATA", f"unsupported DATA {' '.join(data)!r} (expected one of {PCD_FORMATS})")
    hdr.update(names=names, codes=codes, counts=counts, points=points, data=data[0].lower())
    return hdr


def _pcd_dtype(hdr) -> np.dtype:
    items = []
    for i, (name, code, count) in enumerate(zip(hdr["names"], hdr["codes"], hdr["counts"], strict=True)):
        key = f"_ pad{i}" if name == "_" else name  # a space: no header name can be the same
        items.append((key, "<" + code, (count,)) if count > 1 else (key, "<" + code))
    return np.dtype(items)


def read_pcd(path) -> PointCloud:
    """Read a PCD file (DATA ascii, binary or binary_compressed)."""
    buf = _read_bytes(path)
    hdr = _pcd_header(path, buf)
    off, n, names = hdr["offset"], hdr["points"], hdr["names"]
    dtype = _pcd_dtype(hdr)
    keep = [(name, code, count) for name, code, count in zip(names, hdr["codes"], hdr["counts"], strict=True)]
    keep = [k for k in keep if k[0] != "_"]
    have = len(buf) - off
    if hdr["data"] == "ascii":
        spec = [(nm, np.dtype(code), cnt, nm in ("rgb", "rgba") and code == "f4") for nm, code, cnt in keep]
        cols = _parse_ascii_table(path, buf, off, len(buf), n, spec, "point")
    elif hdr["data"] == "binary":
        need = n * dtype.itemsize
        if have < need:
            raise CloudFileError(
                path,
                f"byte offset {len(buf)}",
                f"truncated binary data: expected {n} points x {dtype.itemsize} bytes = {need} bytes from byte "
                f"offset {off}, found {have}",
            )
        arr = np.frombuffer(buf, dtype=dtype, count=n, offset=off) if n else np.empty(0, dtype)
        cols = {nm: arr[nm] for nm, _, _ in keep}
    else:
        cols = _pcd_compressed(path, buf, off, n, dtype, keep)
    return _cloud_from_columns(path, cols, n, "FIELDS")


def _pcd_compressed(path, buf, off, n, dtype, keep) -> dict[str, np.ndarray]:
    have = len(buf) - off
    if have < 8:
        raise CloudFileError(
            path,
            f"byte offset {len(buf)}",
            f"truncated binary_compressed data: expected an 8-byte size header at byte offset {off}, "
            f"found {have} bytes",
        )
    csize, usize = struct.unpack_from("<II", buf, off)
    need = n * dtype.itemsize
    if usize != need:
        raise CloudFileError(
            path,
            f"byte offset {off + 4}",
            f"uncompressed size {usize} differs from POINTS x point size = {n} x {dtype.itemsize} = {need} bytes",
        )
    if have - 8 < csize:
        raise CloudFileError(
            path,
            f"byte offset {len(buf)}",
            f"truncated binary_compressed data: expected {csize} compressed bytes from byte offset {off + 8}, "
            f"found {have - 8}",
        )
    if usize > _LZF_MAX_RATIO * csize:
        raise CloudFileError(
            path,
            f"byte offset {off}",
            f"{csize} LZF bytes cannot expand to the declared {usize} bytes (at most {_LZF_MAX_RATIO} x)",
        )
    src = np.frombuffer(buf, dtype=np.uint8, count=csize, offset=off + 8) if csize else np.empty(0, np.uint8)
    try:
        raw = _lzf_decompress_array(src, usize)
    except LZFError as e:
        raise CloudFileError(path, f"byte offset {off + 8 + e.offset}", f"corrupt LZF data: {e.reason}") from None
    cols = {}
    pos = 0
    for name in dtype.names:
        sub = dtype.fields[name][0]
        nbytes = n * sub.itemsize
        if not name.startswith("_ pad"):
            base = sub.base if sub.shape else sub
            col = raw[pos : pos + nbytes].view(base)
            cols[name] = col.reshape((n, *sub.shape)) if sub.shape else col
        pos += nbytes
    return {name: cols[name] for name, _, _ in keep}


_PCD_WRITE_TYPES = {"f": "F", "u": "U", "i": "I"}


def write_pcd(path, cloud: PointCloud, *, format: str = "binary") -> Path:
    """Write a PCD v0.7 file; ``format`` is ``"ascii"``, ``"binary"`` or ``"binary_compressed"``."""
    if format not in PCD_FORMATS:
        raise CloudFileError(path, "format", f"unknown PCD format {format!r} (expected one of {PCD_FORMATS})")
    cols = _write_columns(path, cloud, max_ndim=2)
    types, sizes, counts = [], [], []
    for name, arr in cols:
        if name not in _XYZ:
            _check_field_name(path, name, forbidden=("_",))
        t = _PCD_WRITE_TYPES.get(arr.dtype.kind)
        if t is None or (t, arr.dtype.itemsize) not in _PCD_TYPES:
            raise CloudFileError(path, f"field {name!r}", f"dtype {arr.dtype} cannot be stored in a PCD file")
        types.append(t)
        sizes.append(str(arr.dtype.itemsize))
        counts.append(str(arr.shape[1] if arr.ndim == 2 else 1))
    n = len(cloud)
    header = (
        "# .PCD v0.7 - Point Cloud Data file format\n"
        "VERSION 0.7\n"
        f"FIELDS {' '.join(c[0] for c in cols)}\n"
        f"SIZE {' '.join(sizes)}\n"
        f"TYPE {' '.join(types)}\n"
        f"COUNT {' '.join(counts)}\n"
        f"WIDTH {n}\n"
        "HEIGHT 1\n"
        "VIEWPOINT 0 0 0 1 0 0 0\n"
        f"POINTS {n}\n"
        f"DATA {format}\n"
    ).encode("ascii")
    if format == "ascii":
        body = _format_ascii_rows(cols, packed_rgb=True).encode("ascii")
    elif format == "binary":
        body = _structured(cols, "<").tobytes()
    else:
        raw = b"".join(np.ascontiguousarray(a, dtype=a.dtype.newbyteorder("<")).tobytes() for _, a in cols)
        comp = _lzf_compress_array(np.frombuffer(raw, dtype=np.uint8))
        body = struct.pack("<II", comp.size, len(raw)) + comp.tobytes()
    return atomic_write_bytes(path, header + body)


def _structured(cols, endian: str) -> np.ndarray:
    items = []
    for name, arr in cols:
        dt = arr.dtype.newbyteorder(endian)
        items.append((name, dt, arr.shape[1:]) if arr.ndim > 1 else (name, dt))
    out = np.empty(cols[0][1].shape[0], dtype=np.dtype(items))
    for name, arr in cols:
        out[name] = arr
    return out


# ---------------------------------------------------------------------------------------------------------------------
# PLY

_PLY_TYPES = {
    "char": "i1",
    "int8": "i1",
    "uchar": "u1",
    "uint8": "u1",
    "short": "i2",
    "int16": "i2",
    "ushort": "u2",
    "uint16": "u2",
    "int": "i4",
    "int32": "i4",
    "uint": "u4",
    "uint32": "u4",
    "float": "f4",
    "float32": "f4",
    "double": "f8",
    "float64": "f8",
}
_PLY_WRITE_NAMES = {"i1": "char", "u1": "uchar", "i2": "short", "u2": "ushort", "i4": "int", "u4": "uint"}
_PLY_WRITE_NAMES.update({"f4": "float", "f8": "double"})


def _ply_header(path, buf: bytes) -> tuple[str, list[dict], int]:
    """``(format, elements, data offset)``; each element is ``{name, count, props, where}``."""
    if not buf.startswith(b"ply") or buf[3:4] not in (b"\n", b"\r"):
        raise CloudFileError(path, "byte offset 0", "not a PLY file (the first line must be 'ply')")
    fmt = None
    elements: list[dict] = []
    pos, n = 4 if buf[3:4] == b"\n" else 5 if buf[3:5] == b"\r\n" else len(buf), len(buf)
    while True:
        if pos >= n:
            raise CloudFileError(path, "end_header", f"the header ends at byte offset {n} without end_header")
        nl = buf.find(b"\n", pos)
        stop = n if nl < 0 else nl
        line_start, chunk, pos = pos, buf[pos:stop], stop + 1 if nl >= 0 else n
        try:
            line = chunk.decode("ascii").strip()
        except UnicodeDecodeError as e:
            where = f"byte offset {line_start + e.start}"
            raise CloudFileError(path, where, "non-ASCII byte in the PLY header") from None
        words = line.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        key = words[0]
        if key == "end_header":
            break
        if key == "format":
            if len(words) != 3 or words[1] not in PLY_FORMATS:
                raise CloudFileError(path, "format", f"unsupported format {line!r} (expected one of {PLY_FORMATS})")
            if words[2] not in ("1.0", "1"):
                raise CloudFileError(path, "format", f"unsupported PLY version {words[2]!r} (expected 1.0)")
            fmt = words[1]
        elif key == "element":
            if len(words) != 3:
                raise CloudFileError(path, "element", f"expected 'element <name> <count>', got {line!r}")
            try:
                count = int(words[2])
            except ValueError:
                count = -1
            if count < 0:
                raise CloudFileError(path, f"element {words[1]}", f"count {words[2]!r} is not an integer >= 0")
            if any(e["name"] == words[1] for e in elements):
                raise CloudFileError(path, f"element {words[1]}", "declared twice")
            elements.append({"name": words[1], "count": count, "props": []})
        elif key == "property":
            if not elements:
                raise CloudFileError(path, "property", f"{line!r} comes before any element")
            elements[-1]["props"].append(_ply_property(path, words, line))
        else:
            raise CloudFileError(path, key, f"unknown PLY header keyword at byte offset {line_start}")
    if fmt is None:
        raise CloudFileError(path, "format", "missing format line")
    for e in elements:
        names = [p["name"] for p in e["props"]]
        dup = sorted({x for x in names if names.count(x) > 1})
        if dup:
            raise CloudFileError(path, f"element {e['name']}", f"duplicate property names {dup}")
    return fmt, elements, pos


def _ply_property(path, words, line) -> dict:
    if len(words) == 3:
        code = _PLY_TYPES.get(words[1])
        if code is None:
            raise CloudFileError(path, f"property {words[2]}", f"unsupported type {words[1]!r}")
        return {"name": words[2], "code": code, "list": None}
    if len(words) == 5 and words[1] == "list":
        ccode, icode = _PLY_TYPES.get(words[2]), _PLY_TYPES.get(words[3])
        if ccode is None or ccode[0] == "f":
            raise CloudFileError(path, f"property {words[4]}", f"unsupported list count type {words[2]!r}")
        if icode is None:
            raise CloudFileError(path, f"property {words[4]}", f"unsupported list item type {words[3]!r}")
        return {"name": words[4], "code": icode, "list": ccode}
    raise CloudFileError(path, "property", f"expected 'property <type> <name>' or a list property, got {line!r}")


@nb.njit(cache=True, nogil=True)
def _ply_walk(a, pos, count, is_list, sizes, csizes, csigned, big):  # pragma: no cover - compiled
    """Skip ``count`` binary records; returns ``(status, position, record)``: 1 truncated, 2 negative count."""
    n = a.size
    for i in range(count):
        for j in range(is_list.size):
            if is_list[j]:
                cs = csizes[j]
                if pos + cs > n:
                    return 1, pos, i
                v = np.int64(0)
                for b in range(cs):
                    byte = np.int64(a[pos + b]) if big else np.int64(a[pos + cs - 1 - b])
                    v = (v << 8) | byte
                if csigned[j] and v >= (np.int64(1) << (8 * cs - 1)):
                    v -= np.int64(1) << (8 * cs)
                if v < 0:
                    return 2, pos, i
                pos += cs + v * sizes[j]
            else:
                pos += sizes[j]
        if pos > n:
            return 1, pos, i
    return 0, pos, count


def _ply_skip_binary(path, a: np.ndarray, pos: int, elem: dict, big: bool) -> int:
    props = elem["props"]
    if not any(p["list"] for p in props):
        size = sum(np.dtype(p["code"]).itemsize for p in props)
        end = pos + size * elem["count"]
        if end > a.size:
            _ply_truncated(path, a.size, elem, pos, end - pos)
        return end
    is_list = np.array([p["list"] is not None for p in props], dtype=np.bool_)
    sizes = np.array([np.dtype(p["code"]).itemsize for p in props], dtype=np.int64)
    csizes = np.array([np.dtype(p["list"]).itemsize if p["list"] else 0 for p in props], dtype=np.int64)
    csigned = np.array([bool(p["list"]) and p["list"][0] == "i" for p in props], dtype=np.bool_)
    status, end, rec = _ply_walk(a, pos, elem["count"], is_list, sizes, csizes, csigned, big)
    if status == 1:
        raise CloudFileError(
            path,
            f"byte offset {a.size}",
            f"truncated element {elem['name']!r}: the file ends in record {rec} of {elem['count']} "
            f"(the element starts at byte offset {pos})",
        )
    if status == 2:
        raise CloudFileError(path, f"byte offset {end}", f"element {elem['name']!r} record {rec}: negative list count")
    return int(end)


def _ply_truncated(path, size, elem, start, need):
    raise CloudFileError(
        path,
        f"byte offset {size}",
        f"truncated element {elem['name']!r}: expected {elem['count']} records = {need} bytes from byte offset "
        f"{start}, found {size - start}",
    )


def read_ply(path) -> PointCloud:
    """Read the ``vertex`` element of a PLY file (ascii or binary, either byte order)."""
    buf = _read_bytes(path)
    fmt, elements, off = _ply_header(path, buf)
    vi = next((i for i, e in enumerate(elements) if e["name"] == "vertex"), None)
    if vi is None:
        raise CloudFileError(path, "element vertex", "no vertex element in the header")
    vertex = elements[vi]
    for p in vertex["props"]:
        if p["list"]:
            raise CloudFileError(path, f"property {p['name']}", "list properties of vertices are not supported")
    names = [p["name"] for p in vertex["props"]]
    missing = [c for c in _XYZ if c not in names]
    if missing:
        raise CloudFileError(path, "element vertex", f"no {', '.join(missing)} property (found {', '.join(names)})")
    n = vertex["count"]
    a = np.frombuffer(buf, dtype=np.uint8)
    if fmt == "ascii":
        pos = off
        for e in elements[:vi]:
            pos = _ply_skip_ascii(path, a, pos, e)
        end = _ply_skip_ascii(path, a, pos, vertex)
        spec = [(p["name"], np.dtype(p["code"]), 1, False) for p in vertex["props"]]
        cols = _parse_ascii_table(path, buf, pos, end, n, spec, "vertex")
        for e in elements[vi + 1 :]:
            end = _ply_skip_ascii(path, a, end, e)
    else:
        big = fmt == "binary_big_endian"
        pos = off
        for e in elements[:vi]:
            pos = _ply_skip_binary(path, a, pos, e, big)
        endian = ">" if big else "<"
        dtype = np.dtype([(p["name"], endian + p["code"]) for p in vertex["props"]])
        need = n * dtype.itemsize
        if pos + need > len(buf):
            _ply_truncated(path, len(buf), vertex, pos, need)
        arr = np.frombuffer(buf, dtype=dtype, count=n, offset=pos) if n else np.empty(0, dtype)
        cols = {p["name"]: arr[p["name"]] for p in vertex["props"]}
        end = pos + need
        for e in elements[vi + 1 :]:
            end = _ply_skip_binary(path, a, end, e, big)
    return _cloud_from_columns(path, cols, n, "element vertex")


def _ply_skip_ascii(path, a: np.ndarray, pos: int, elem: dict) -> int:
    end, found = _skip_text_lines(a, pos, elem["count"])
    if found < elem["count"]:
        raise CloudFileError(
            path,
            f"byte offset {a.size}",
            f"truncated element {elem['name']!r}: expected {elem['count']} lines from byte offset {pos}, found {found}",
        )
    return int(end)


def write_ply(path, cloud: PointCloud, *, format: str = "binary_little_endian") -> Path:
    """Write a PLY file with one ``vertex`` element (x, y, z as float, then every field)."""
    if format not in PLY_FORMATS:
        raise CloudFileError(path, "format", f"unknown PLY format {format!r} (expected one of {PLY_FORMATS})")
    cols = _write_columns(path, cloud, max_ndim=1)
    lines = ["ply", f"format {format} 1.0", "comment written by lidarnav", f"element vertex {len(cloud)}"]
    for name, arr in cols:
        if name not in _XYZ:
            _check_field_name(path, name)
        tname = _PLY_WRITE_NAMES.get(f"{arr.dtype.kind}{arr.dtype.itemsize}")
        if tname is None:
            raise CloudFileError(
                path, f"field {name!r}", f"dtype {arr.dtype} has no PLY type (PLY has 8/16/32-bit ints, float, double)"
            )
        lines.append(f"property {tname} {name}")
    lines.append("end_header")
    header = ("\n".join(lines) + "\n").encode("ascii")
    if format == "ascii":
        body = _format_ascii_rows(cols, packed_rgb=False).encode("ascii")
    else:
        body = _structured(cols, ">" if format == "binary_big_endian" else "<").tobytes()
    return atomic_write_bytes(path, header + body)


# ---------------------------------------------------------------------------------------------------------------------
# KITTI .bin


def read_kitti_bin(path) -> PointCloud:
    """Read a KITTI Velodyne scan: little-endian float32 ``(x, y, z, reflectance)`` records."""
    buf = _read_bytes(path)
    if len(buf) % 16:
        whole = len(buf) - len(buf) % 16
        raise CloudFileError(
            path,
            f"byte offset {whole}",
            f"file size {len(buf)} is not a multiple of 16 bytes (float32 x, y, z, reflectance): "
            f"{whole // 16} whole records, then {len(buf) % 16} stray bytes at byte offset {whole}",
        )
    rec = np.frombuffer(buf, dtype="<f4").reshape(-1, 4)
    return PointCloud(np.array(rec[:, :3], dtype=np.float32), {"intensity": np.array(rec[:, 3], dtype=np.float32)})


def write_kitti_bin(path, cloud: PointCloud) -> Path:
    """Write a KITTI ``.bin``: xyz and the ``intensity`` field (zeros when absent); other fields are dropped."""
    rec = np.zeros((len(cloud), 4), dtype="<f4")
    rec[:, :3] = cloud.xyz
    if "intensity" in cloud.fields:
        inten = np.asarray(cloud.fields["intensity"])
        if inten.ndim != 1:
            raise CloudFileError(path, "field 'intensity'", f"must be (N,), got shape {inten.shape}")
        rec[:, 3] = inten
    return atomic_write_bytes(path, rec.tobytes())


# ---------------------------------------------------------------------------------------------------------------------
# .npy


def read_npy(path) -> PointCloud:
    """Read an ``.npy`` array: ``(N, 3)``, ``(N, >=4)`` (4th column intensity) or structured with x, y, z."""
    buf = _read_bytes(path)
    arr = _npy_array(path, buf)
    if arr.dtype.names is not None:
        arr = arr.reshape(-1)
        cols = {name: arr[name] for name in arr.dtype.names}
        return _cloud_from_columns(path, cols, arr.shape[0], "dtype")
    if arr.ndim != 2 or arr.shape[1] < 3 or arr.dtype.kind not in "fiu":
        raise CloudFileError(
            path,
            "shape",
            f"expected an (N, 3) or (N, >=4) numeric array or a structured array with x, y, z; got shape "
            f"{arr.shape} {arr.dtype}",
        )
    fields = {"intensity": _native(arr[:, 3])} if arr.shape[1] >= 4 else {}
    with np.errstate(over="ignore", invalid="ignore"):  # float64 beyond float32 range becomes inf
        xyz = np.array(arr[:, :3], dtype=np.float32)
    return PointCloud(xyz, fields)


def npy_array_from_bytes(path, buf: bytes) -> np.ndarray:
    """The array of ``.npy`` bytes (a read-only view, no pickles), checked against the bytes there are before
    anything is allocated; :class:`CloudFileError` (``path``, header or byte offset) for anything malformed."""
    return _npy_array(path, buf)


def _npy_array(path, buf: bytes) -> np.ndarray:
    f = io.BytesIO(buf)
    fmt = np.lib.format
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SyntaxWarning)  # from literal_eval of a garbled header
            warnings.simplefilter("ignore", DeprecationWarning)  # (invalid escape sequences, on older Pythons)
            version = fmt.read_magic(f)
            if version == (1, 0):
                shape, fortran, dtype = fmt.read_array_header_1_0(f)
            elif version == (2, 0):
                shape, fortran, dtype = fmt.read_array_header_2_0(f)
            else:
                raise ValueError(f"unsupported .npy format version {version}")
    except Exception as e:  # numpy's header parser raises ValueError, SyntaxError, TokenError, ... on garbage
        raise CloudFileError(path, "header", f"not a readable .npy header: {type(e).__name__}: {e}") from None
    if dtype.hasobject:
        raise CloudFileError(path, "header", f"dtype {dtype} holds Python objects, which are not read")
    if dtype.subdtype is not None or dtype.itemsize == 0:
        raise CloudFileError(path, "header", f"dtype {dtype} is not a scalar or structured element type")
    if not all(type(s) is int and s >= 0 for s in shape):  # the header parser lets (True, 5) and (4, -1) through
        raise CloudFileError(path, "header", f"shape {shape!r} is not a tuple of integers >= 0")
    if len(shape) > 32:
        raise CloudFileError(path, "header", f"{len(shape)} dimensions (numpy allows at most 32)")
    off = f.tell()
    count = math.prod(shape)  # Python ints: a claimed shape cannot overflow
    need = count * dtype.itemsize
    if len(buf) - off < need:
        raise CloudFileError(
            path,
            f"byte offset {len(buf)}",
            f"truncated array data: shape {shape} {dtype} needs {need} bytes from byte offset {off}, "
            f"found {len(buf) - off}",
        )
    flat = np.frombuffer(buf, dtype=dtype, count=count, offset=off) if count else np.empty(0, dtype)
    return flat.reshape(shape, order="F" if fortran else "C")


def write_npy(path, cloud: PointCloud) -> Path:
    """Write a structured ``.npy`` (x, y, z float32, then every field with its dtype and shape): lossless."""
    if not isinstance(cloud, PointCloud):
        raise TypeError(f"expected a PointCloud, got {type(cloud).__name__}")
    items = [(c, np.float32) for c in _XYZ]
    for name, arr in cloud.fields.items():
        if not isinstance(name, str) or not name or name in _XYZ:
            raise CloudFileError(path, f"field {name!r}", "a field name must be a non-empty string other than x, y, z")
        arr = np.asarray(arr)
        if arr.dtype.hasobject:
            raise CloudFileError(path, f"field {name!r}", f"dtype {arr.dtype} holds Python objects")
        items.append((name, arr.dtype, arr.shape[1:]))
    out = np.empty(len(cloud), dtype=np.dtype(items))
    for i, c in enumerate(_XYZ):
        out[c] = cloud.xyz[:, i]
    for name, arr in cloud.fields.items():
        out[name] = arr
    bio = io.BytesIO()
    np.save(bio, out, allow_pickle=False)
    return atomic_write_bytes(path, bio.getvalue())
