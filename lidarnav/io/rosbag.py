"""ROS1 bags with ``sensor_msgs/LaserScan`` (+ optional ``nav_msgs/Odometry``) into a :class:`LaserLog`.

Messages are decoded with the ``rosbags`` package (ROS1 Noetic type store). Bags are opened with
``rosbags.rosbag1.Reader``; a bag whose index that reader rejects (the old-style index of the
``laser_scan_matcher`` demo bag trips an assertion in ``read_index_data``) is read by a small sequential scan of its
records instead: every chunk is decompressed in file order and its connection and message records are taken as they
come, so no index is needed.

- Scan time: ``header.stamp`` (falls back to the bag time when the stamp is zero). Bearings
  ``angle_min + i * angle_increment``; ``range_min`` / ``range_max`` from the message.
- Odometry: ``pose.pose`` (x, y, yaw) interpolated linearly to each scan time (yaw unwrapped first); scans before the
  first or after the last odometry message take the nearest one. Without an odometry topic the odometry is zero and
  ``log.meta["has_odometry"]`` is False.
- Laser offset: a ``/tf_static`` transform whose child frame is the scan's ``frame_id``.
- Topics: ``scan_topic`` / ``odom_topic`` when given, else the only topic of the type (``/scan`` / ``/odom`` when
  there are several).
"""

from __future__ import annotations

import bz2
import math
import struct
from pathlib import Path

import numpy as np

from lidarnav.errors import LogFileError
from lidarnav.io.laserlog import LaserLog, ScanRecord

SCAN_TYPE = "sensor_msgs/msg/LaserScan"
ODOM_TYPE = "nav_msgs/msg/Odometry"
TF_TYPE = "tf2_msgs/msg/TFMessage"


def _norm_type(t: str) -> str:
    parts = t.split("/")
    return f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2 else t


def _fields(buf: bytes, path: Path, pos: int) -> dict[str, bytes]:
    out: dict[str, bytes] = {}
    i = 0
    while i < len(buf):
        if i + 4 > len(buf):
            raise LogFileError(path, 0, f"byte offset {pos}: truncated record header")
        (n,) = struct.unpack_from("<I", buf, i)
        i += 4
        f = buf[i : i + n]
        i += n
        k = f.find(b"=")
        if k < 0:
            raise LogFileError(path, 0, f"byte offset {pos}: header field without '='")
        out[f[:k].decode("ascii", "replace")] = f[k + 1 :]
    return out


def _records(data: bytes, path: Path, base: int = 0):
    """Yield (header fields, data, offset) of the records in a byte buffer."""
    i = 0
    n = len(data)
    while i < n:
        if i + 4 > n:
            raise LogFileError(path, 0, f"byte offset {base + i}: truncated record")
        (hl,) = struct.unpack_from("<I", data, i)
        h = data[i + 4 : i + 4 + hl]
        j = i + 4 + hl
        if j + 4 > n:
            raise LogFileError(path, 0, f"byte offset {base + i}: truncated record")
        (dl,) = struct.unpack_from("<I", data, j)
        fields = _fields(h, path, base + i)
        if fields.get("op") == b"\x04" and fields.get("ver") == b"\x01\x00\x00\x00" and "count" in fields:
            # index data v1 holds count * 12 bytes; old writers stored a wrong data length here
            if len(fields["count"]) != 4:
                raise LogFileError(path, 0, f"byte offset {base + i}: index record 'count' of the wrong size")
            dl = 12 * struct.unpack("<I", fields["count"])[0]
        d = data[j + 4 : j + 4 + dl]
        if len(h) != hl or len(d) != dl:
            raise LogFileError(path, 0, f"byte offset {base + i}: record runs past the end of the file")
        yield fields, d, base + i
        i = j + 4 + dl


_MAX_CHUNK_RATIO = 1000  # a chunk may expand to at most this many times its compressed size (plus 1 MiB)


def _u32(path: Path, hdr: dict[str, bytes], key: str, off: int, fmt: str = "<I") -> tuple:
    v = hdr.get(key)
    if v is None or len(v) != struct.calcsize(fmt):
        raise LogFileError(path, 0, f"byte offset {off}: record header field {key!r} missing or of the wrong size")
    return struct.unpack(fmt, v)


def _decompress(path: Path, comp: str, d: bytes, declared: int | None, off: int) -> bytes:
    """A chunk's records; never more than the declared size or ``_MAX_CHUNK_RATIO`` times the compressed size."""
    limit = _MAX_CHUNK_RATIO * len(d) + (1 << 20)
    if declared is not None:
        limit = min(limit, declared)
    try:
        if comp == "bz2":
            dec = bz2.BZ2Decompressor()
            out = dec.decompress(d, max_length=limit + 1)
            complete = dec.eof
        else:
            import lz4.frame  # type: ignore[import-not-found]

            dec = lz4.frame.LZ4FrameDecompressor()
            out = dec.decompress(d, max_length=limit + 1)
            complete = dec.eof
    except ImportError:
        raise LogFileError(path, 0, f"byte offset {off}: lz4 chunks need the lz4 package") from None
    except (OSError, ValueError, EOFError, RuntimeError) as e:
        raise LogFileError(path, 0, f"byte offset {off}: corrupt {comp} chunk ({e})") from None
    if len(out) > limit:
        raise LogFileError(path, 0, f"byte offset {off}: {comp} chunk expands beyond {limit} bytes")
    if not complete:
        raise LogFileError(path, 0, f"byte offset {off}: truncated {comp} chunk")
    return out


def _sequential_messages(path: Path):
    """(topic, msgtype, bag_time_ns, raw, msgdef) of every message, scanning chunks in file order (no index)."""
    try:
        data = path.read_bytes()
    except OSError as e:
        raise LogFileError(path, 0, f"cannot read: {e.strerror or e}") from None
    magic = b"#ROSBAG V2.0\n"
    if not data.startswith(magic):
        raise LogFileError(path, 0, "not a ROS1 bag v2.0 (bad magic)")
    conns: dict[int, tuple[str, str, str]] = {}

    def text(v: bytes, off: int, what: str) -> str:
        try:
            return v.decode("utf-8")
        except UnicodeDecodeError:
            raise LogFileError(path, 0, f"byte offset {off}: {what} is not UTF-8 text") from None

    def walk(buf: bytes, base: int, in_chunk: bool):
        for hdr, d, off in _records(buf, path, base):
            op = hdr.get("op", b"\x00")[:1]
            if op == b"\x05":  # chunk
                if in_chunk:
                    raise LogFileError(path, 0, f"byte offset {off}: a chunk inside a chunk")
                comp = text(hdr.get("compression", b"none"), off, "the chunk compression")
                declared = _u32(path, hdr, "size", off)[0] if "size" in hdr else None
                if comp == "none":
                    inner = d
                elif comp in ("bz2", "lz4"):
                    inner = _decompress(path, comp, d, declared, off)
                else:
                    raise LogFileError(path, 0, f"byte offset {off}: unknown chunk compression {comp!r}")
                yield from walk(inner, off, True)
            elif op == b"\x07":  # connection
                (cid,) = _u32(path, hdr, "conn", off)
                ch = _fields(d, path, off)
                topic = text(hdr.get("topic", ch.get("topic", b"")), off, "the topic")
                mdef = ch.get("message_definition", b"").decode("utf-8", "replace")
                conns[cid] = (topic, _norm_type(text(ch.get("type", b""), off, "the message type")), mdef)
            elif op == b"\x02":  # message data
                (cid,) = _u32(path, hdr, "conn", off)
                sec, nsec = _u32(path, hdr, "time", off, "<II")
                if cid not in conns:
                    raise LogFileError(path, 0, f"byte offset {off}: message on unknown connection {cid}")
                topic, mt, mdef = conns[cid]
                yield topic, mt, sec * 1_000_000_000 + nsec, d, mdef

    yield from walk(data[len(magic) :], len(magic), False)


def _indexed_messages(path: Path):
    from rosbags.rosbag1 import Reader

    with Reader(path) as r:
        for c, t, raw in r.messages():
            yield c.topic, _norm_type(c.msgtype), t, raw, c.msgdef.data


def _register(ts, defs: dict[str, str], path: Path) -> None:
    """Add the bag's own definitions of message types the Noetic store does not know (tf2_msgs, custom)."""
    from rosbags.typesys import get_types_from_msg

    add = {}
    for mt, text in defs.items():
        if mt in ts.fielddefs or not text:
            continue
        try:
            add.update(get_types_from_msg(text, mt))
        except Exception:  # noqa: BLE001 - a type we cannot parse is only a problem if we need it
            continue
    if add:
        try:
            ts.register(add)
        except Exception:  # noqa: BLE001
            pass


def _yaw(q) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _pick(topics: dict[str, str], want: str, given: str | None, default: str, path: Path, required: bool):
    if given:
        if given not in topics:
            raise LogFileError(path, 0, f"topic {given!r} not in the bag (topics: {sorted(topics)})")
        if topics[given] != want:
            raise LogFileError(path, 0, f"topic {given!r} is {topics[given]}, expected {want}")
        return given
    cands = sorted(t for t, ty in topics.items() if ty == want)
    if not cands:
        if required:
            raise LogFileError(path, 0, f"no {want} topic in the bag (topics: {sorted(topics)})")
        return None
    if len(cands) == 1:
        return cands[0]
    return default if default in cands else cands[0]


def interpolate_poses(t_src: np.ndarray, poses: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(x, y, theta) poses at times ``t`` by linear interpolation (theta unwrapped), clamped at the ends."""
    order = np.argsort(t_src, kind="stable")
    ts, ps = t_src[order], poses[order]
    th = np.unwrap(ps[:, 2])
    out = np.stack([np.interp(t, ts, ps[:, 0]), np.interp(t, ts, ps[:, 1]), np.interp(t, ts, th)], axis=1)
    out[:, 2] = (out[:, 2] + np.pi) % (2 * np.pi) - np.pi
    return out


def read_rosbag(path, scan_topic: str | None = None, odom_topic: str | None = None,
                max_scans: int | None = None) -> LaserLog:
    """Read LaserScan (+ Odometry, tf) messages of a ROS1 bag into a :class:`LaserLog` (see the module doc)."""
    from rosbags.typesys import Stores, get_typestore

    path = Path(path)
    if not path.is_file():
        raise LogFileError(path, 0, "file not found")
    ts = get_typestore(Stores.ROS1_NOETIC)
    reader = "rosbags"
    try:
        msgs = list(_indexed_messages(path))
    except LogFileError:
        raise
    except Exception:  # noqa: BLE001 - rosbags rejects old-style indexes with AssertionError / ReaderError
        reader = "sequential"
        msgs = list(_sequential_messages(path))
    topics: dict[str, str] = {}
    defs: dict[str, str] = {}
    for topic, mt, _, _, mdef in msgs:
        topics.setdefault(topic, mt)
        defs.setdefault(mt, mdef)
    _register(ts, defs, path)
    st = _pick(topics, SCAN_TYPE, scan_topic, "/scan", path, True)
    ot = _pick(topics, ODOM_TYPE, odom_topic, "/odom", path, False)
    scans_raw, odom_rows, static_tf = [], [], {}
    for topic, mt, tbag, raw, _ in msgs:
        try:
            if topic == st:
                m = ts.deserialize_ros1(raw, SCAN_TYPE)
                stamp = m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
                scans_raw.append((stamp if stamp > 0 else tbag * 1e-9, m))
            elif ot is not None and topic == ot:
                m = ts.deserialize_ros1(raw, ODOM_TYPE)
                stamp = m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
                p = m.pose.pose
                odom_rows.append((stamp if stamp > 0 else tbag * 1e-9, p.position.x, p.position.y, _yaw(p.orientation)))
            elif mt == TF_TYPE and topic == "/tf_static":
                m = ts.deserialize_ros1(raw, TF_TYPE)
                for tr in m.transforms:
                    child = tr.child_frame_id.lstrip("/")
                    q, v = tr.transform.rotation, tr.transform.translation
                    static_tf[child] = np.array([v.x, v.y, _yaw(q)])
        except Exception as e:  # noqa: BLE001 - report which message failed
            raise LogFileError(path, 0, f"cannot decode a {mt} message on {topic} at bag time {tbag}: {e}") from e
    if not scans_raw:
        raise LogFileError(path, 0, f"no messages on {st}")
    scans_raw.sort(key=lambda x: x[0])
    if max_scans is not None:
        scans_raw = scans_raw[:max_scans]
    times = np.array([s[0] for s in scans_raw])
    if odom_rows:
        o = np.array(odom_rows)
        odom = interpolate_poses(o[:, 0], o[:, 1:], times)
    else:
        odom = np.zeros((len(times), 3))
    cache: dict[tuple, np.ndarray] = {}
    scans = []
    for (t, m), od in zip(scans_raw, odom, strict=True):
        r = np.asarray(m.ranges, dtype=np.float64)
        key = (r.shape[0], float(m.angle_min), float(m.angle_increment))
        ang = cache.get(key)
        if ang is None:
            ang = m.angle_min + m.angle_increment * np.arange(r.shape[0])
            ang.setflags(write=False)
            cache[key] = ang
        off = static_tf.get(m.header.frame_id.lstrip("/"), np.zeros(3))
        scans.append(ScanRecord(t=float(t), ranges=r, angles=ang, odom=od.copy(), range_max=float(m.range_max),
                                range_min=float(m.range_min), laser_offset=off.copy()))
    meta = {"format": "rosbag1", "reader": reader, "scan_topic": st, "odom_topic": ot,
            "has_odometry": bool(odom_rows), "topics": topics}
    return LaserLog(scans=scans, source=str(path), meta=meta)
