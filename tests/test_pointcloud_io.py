"""Point cloud files: PCD (ascii/binary/binary_compressed), PLY, KITTI .bin, .npy, and the LZF codec."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lidarnav.errors import CloudFileError
from lidarnav.io.pointcloud_io import (
    LZFError,
    lzf_compress,
    lzf_decompress,
    read_cloud,
    write_cloud,
)
from lidarnav.pointcloud import PointCloud

SETTINGS = settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])

PCD_DTYPES = ["f2", "f4", "f8", "u1", "u2", "u4", "u8", "i1", "i2", "i4", "i8"]
PLY_DTYPES = ["f4", "f8", "u1", "u2", "u4", "i1", "i2", "i4"]
FIELD_NAMES = ["intensity", "ring", "t", "rgb", "curvature", "label", "normal", "reflectivity"]

# (suffix, format, field dtypes, allow COUNT > 1, exact bits for floats)
FORMATS = [
    (".pcd", "ascii", PCD_DTYPES, True, False),
    (".pcd", "binary", PCD_DTYPES, True, True),
    (".pcd", "binary_compressed", PCD_DTYPES, True, True),
    (".ply", "ascii", PLY_DTYPES, False, False),
    (".ply", "binary_little_endian", PLY_DTYPES, False, True),
    (".ply", "binary_big_endian", PLY_DTYPES, False, True),
    (".npy", None, PCD_DTYPES + ["?"], True, True),
]
FORMAT_IDS = [f"{s[1:]}-{f}" for s, f, *_ in FORMATS]


def _values(rng: np.random.Generator, dtype: str, shape: tuple[int, ...]) -> np.ndarray:
    """Random bit patterns (NaN, inf, subnormals, extremes) mixed with ordinary values."""
    dt = np.dtype(dtype)
    if dt.kind == "b":
        return rng.random(shape) < 0.5
    raw = rng.integers(0, 256, size=int(np.prod(shape)) * dt.itemsize, dtype=np.uint8)
    a = raw.view(dt).reshape(shape).copy()
    if dt.kind == "f":
        nice = rng.normal(0.0, 50.0, shape).astype(dt)
        a = np.where(rng.random(shape) < 0.5, nice, a)
    return a


def _random_cloud(seed: int, n: int, specs) -> PointCloud:
    rng = np.random.default_rng(seed)
    xyz = _values(rng, "f4", (n, 3))
    fields = {name: _values(rng, dt, (n,) if count == 1 else (n, count)) for name, dt, count in specs}
    return PointCloud(xyz, fields)


@st.composite
def clouds(draw, dtypes, allow_count: bool, *, pcd: bool = False):
    n = draw(st.integers(0, 40))
    seed = draw(st.integers(0, 2**32 - 1))
    names = draw(st.lists(st.sampled_from(FIELD_NAMES), unique=True, max_size=4))
    specs = []
    for name in names:
        if pcd and name == "rgb":  # PCL's packed colour: float32 bits, written as an integer in ascii
            specs.append((name, "f4", 1))
            continue
        count = draw(st.sampled_from([1, 1, 2, 3])) if allow_count else 1
        specs.append((name, draw(st.sampled_from(dtypes)), count))
    return _random_cloud(seed, n, specs)


def _bits(a: np.ndarray) -> np.ndarray:
    return a.view(f"u{a.dtype.itemsize}") if a.dtype.kind == "f" else a


def assert_same_cloud(got: PointCloud, want: PointCloud, *, exact_bits: bool, rgb_bits: bool = False) -> None:
    assert len(got) == len(want)
    assert got.xyz.dtype == np.float32 and got.xyz.shape == want.xyz.shape
    assert list(got.fields) == list(want.fields)
    cmp = (lambda a: _bits(a)) if exact_bits else (lambda a: a)
    np.testing.assert_array_equal(cmp(got.xyz), cmp(want.xyz))
    for k, w in want.fields.items():
        g = got.fields[k]
        assert g.dtype == w.dtype, k
        assert g.shape == w.shape, k
        assert g.flags.writeable and g.flags.c_contiguous, k
        if rgb_bits and k == "rgb" and w.dtype == np.float32:
            np.testing.assert_array_equal(_bits(g), _bits(w))  # packed colours keep their bits even in ascii
        else:
            np.testing.assert_array_equal(cmp(g), cmp(w), err_msg=k)


def _raises(path, where: str | None = None, match: str | None = None):
    """Context: a CloudFileError naming ``path`` (and ``where``, and a message part)."""

    class _Ctx:
        def __enter__(self):
            self.cm = pytest.raises(CloudFileError)
            self.info = self.cm.__enter__()
            return self.info

        def __exit__(self, *exc):
            handled = self.cm.__exit__(*exc)
            e = self.info.value
            assert str(path) in str(e)
            if where is not None:
                assert e.where == where, str(e)
            if match is not None:
                assert match in e.message, str(e)
            assert isinstance(e, ValueError)
            return handled

    return _Ctx()


# ---------------------------------------------------------------------------------------------------------------------
# real data


def test_kitti_frames(data_dir):
    folder = data_dir / "kitti_odometry_seq00_frames" / "velodyne"
    if not folder.is_dir():
        pytest.skip("KITTI frames not present")
    files = sorted(folder.glob("*.bin"))
    assert len(files) == 10
    for f in files:
        c = read_cloud(f)
        assert 115_000 < len(c) < 135_000, f
        assert c.xyz.dtype == np.float32 and c.xyz.flags.c_contiguous
        assert np.isfinite(c.xyz).all()
        r = np.linalg.norm(c.xyz[:, :2], axis=1)
        assert r.max() < 130.0 and np.median(r) > 3.0, f  # HDL-64E: ~120 m range
        assert -30.0 < c.xyz[:, 2].min() and c.xyz[:, 2].max() < 10.0, f
        inten = c.fields["intensity"]
        assert inten.dtype == np.float32 and inten.min() >= 0.0 and inten.max() <= 1.0


def test_small_gicp_ply(data_dir):
    folder = data_dir / "small_gicp_scan_pair"
    if not folder.is_dir():
        pytest.skip("small_gicp scan pair not present")
    src = read_cloud(folder / "source.ply")
    assert len(src) == 69792
    assert list(src.fields) == ["scalar_intensity"]
    assert src.fields["scalar_intensity"].dtype == np.float32
    assert np.isfinite(src.xyz).all() and np.abs(src.xyz).max() < 500
    tgt = read_cloud(folder / "target.ply")
    assert len(tgt) > 60_000 and "scalar_intensity" in tgt.fields


def test_kitti_frame_round_trips_through_binary_pcd(data_dir, tmp_path):
    f = data_dir / "kitti_odometry_seq00_frames" / "velodyne" / "000001.bin"
    if not f.is_file():
        pytest.skip("KITTI frame not present")
    c = read_cloud(f)
    p = write_cloud(tmp_path / "frame.pcd", c, format="binary")
    back = read_cloud(p)  # its time (budget 0.1 s) is measured by benchmarks/bench_budgets.py
    assert_same_cloud(back, c, exact_bits=True)


# ---------------------------------------------------------------------------------------------------------------------
# round trips


@pytest.mark.parametrize(("suffix", "fmt", "dtypes", "allow_count", "exact"), FORMATS, ids=FORMAT_IDS)
def test_round_trip(tmp_path, suffix, fmt, dtypes, allow_count, exact):
    @SETTINGS
    @given(clouds(dtypes, allow_count, pcd=suffix == ".pcd"))
    def check(cloud):
        p = write_cloud(tmp_path / f"cloud{suffix}", cloud, format=fmt)
        assert_same_cloud(read_cloud(p), cloud, exact_bits=exact, rgb_bits=suffix == ".pcd")

    check()


@SETTINGS
@given(n=st.integers(0, 50), seed=st.integers(0, 2**32 - 1))
def test_round_trip_kitti_bin(tmp_path, n, seed):
    cloud = _random_cloud(seed, n, [("intensity", "f4", 1)])
    back = read_cloud(write_cloud(tmp_path / "scan.bin", cloud))
    assert_same_cloud(back, cloud, exact_bits=True)


@pytest.mark.parametrize(("suffix", "fmt"), [(s, f) for s, f, *_ in FORMATS] + [(".bin", None)])
def test_empty_cloud_round_trips(tmp_path, suffix, fmt):
    dt = np.float32 if suffix in (".bin", ".ply") else np.uint16
    cloud = PointCloud(np.zeros((0, 3), np.float32), {"intensity": np.zeros(0, dt)})
    back = read_cloud(write_cloud(tmp_path / f"empty{suffix}", cloud, format=fmt))
    assert len(back) == 0 and back.xyz.shape == (0, 3)
    assert back.fields["intensity"].dtype == dt and back.fields["intensity"].shape == (0,)


def test_write_is_atomic_and_replaces(tmp_path):
    p = tmp_path / "sub" / "c.pcd"
    write_cloud(p, _random_cloud(1, 5, []))
    write_cloud(p, _random_cloud(2, 7, []), format="ascii")
    assert len(read_cloud(p)) == 7
    assert [q.name for q in p.parent.iterdir()] == ["c.pcd"]  # no temporary left behind


def test_suffix_is_case_insensitive_and_bool_fields(tmp_path):
    cloud = PointCloud(np.ones((3, 3), np.float32), {"valid": np.array([True, False, True])})
    back = read_cloud(write_cloud(tmp_path / "C.PCD", cloud))
    np.testing.assert_array_equal(back.fields["valid"], [1, 0, 1])
    assert back.fields["valid"].dtype == np.uint8  # PCD has no bool: stored as U1
    back = read_cloud(write_cloud(tmp_path / "c.npy", cloud))
    assert back.fields["valid"].dtype == np.bool_


# ---------------------------------------------------------------------------------------------------------------------
# hand-written files


ASCII_PCD = b"""# .PCD v0.7 - Point Cloud Data file format
VERSION .7
FIELDS x y z intensity ring normal rgb
SIZE 4 4 4 4 2 4 4
TYPE F F F F U F F
COUNT 1 1 1 1 1 3 1
WIDTH 2
HEIGHT 2
VIEWPOINT 0 0 0 1 0 0 0
POINTS 4
DATA ascii
1.5 -2 3e1 0.25 7 0 0 1 4278190335
nan 0 0 1 65535 1 0 0 0

-1 -1 -1 0 0 0.5 0.5 0.5 16711680
4 5 6 7 8 0 1 0 255
"""


def test_hand_written_ascii_pcd(tmp_path):
    p = tmp_path / "hand.pcd"
    p.write_bytes(ASCII_PCD)
    c = read_cloud(p)
    assert len(c) == 4  # organised 2 x 2, read row by row
    np.testing.assert_array_equal(c.xyz[0], [1.5, -2.0, 30.0])
    assert np.isnan(c.xyz[1, 0])
    np.testing.assert_array_equal(c.xyz[3], [4, 5, 6])
    assert list(c.fields) == ["intensity", "ring", "normal", "rgb"]
    assert c.fields["ring"].dtype == np.uint16
    np.testing.assert_array_equal(c.fields["ring"], [7, 65535, 0, 8])
    assert c.fields["normal"].shape == (4, 3) and c.fields["normal"].dtype == np.float32
    np.testing.assert_array_equal(c.fields["normal"][2], [0.5, 0.5, 0.5])
    rgb = c.fields["rgb"]
    assert rgb.dtype == np.float32
    np.testing.assert_array_equal(rgb.view(np.uint32), [0xFF0000FF, 0, 0xFF0000, 0xFF])
    # written back in every PCD encoding, the same cloud comes back
    for fmt in ("ascii", "binary", "binary_compressed"):
        back = read_cloud(write_cloud(tmp_path / f"{fmt}.pcd", c, format=fmt))
        assert_same_cloud(back, c, exact_bits=False, rgb_bits=True)


def test_hand_written_binary_pcd_with_padding_and_double_xyz(tmp_path):
    head = (
        b"VERSION 0.7\nFIELDS x y z _ ring\nSIZE 8 8 8 4 2\nTYPE F F F U U\nCOUNT 1 1 1 1 1\n"
        b"WIDTH 3\nHEIGHT 1\nPOINTS 3\nDATA binary\n"
    )
    recs = [(0.5, 1.0, -2.0, 0xDEADBEEF, 3), (1e3, 2e3, 3e3, 0, 4), (-0.25, 0.0, 9.0, 1, 65535)]
    body = b"".join(struct.pack("<dddIH", *r) for r in recs)
    p = tmp_path / "pad.pcd"
    p.write_bytes(head + body)
    c = read_cloud(p)
    np.testing.assert_array_equal(c.xyz, np.array([r[:3] for r in recs], np.float32))
    assert list(c.fields) == ["ring"]
    np.testing.assert_array_equal(c.fields["ring"], [3, 4, 65535])
    # the same data, binary_compressed: fields one after another, each point-major
    cols = [struct.pack("<3d", *(r[i] for r in recs)) for i in range(3)]
    cols += [struct.pack("<3I", *(r[3] for r in recs)), struct.pack("<3H", *(r[4] for r in recs))]
    raw = b"".join(cols)
    comp = lzf_compress(raw)
    p2 = tmp_path / "pad_c.pcd"
    chead = head.replace(b"DATA binary", b"DATA binary_compressed")
    p2.write_bytes(chead + struct.pack("<II", len(comp), len(raw)) + comp)
    c2 = read_cloud(p2)
    np.testing.assert_array_equal(c2.xyz, c.xyz)
    np.testing.assert_array_equal(c2.fields["ring"], c.fields["ring"])


ASCII_PLY = b"""ply
format ascii 1.0
comment made by hand
element vertex 3
property float32 x
property float32 y
property float32 z
property uchar red
property uint8 green
property uchar blue
property double intensity
element face 2
property list uchar int vertex_indices
end_header
0 0 0 255 0 0 0.5
1 0 0 0 255 0 1e-3
0 1.25 -7 0 0 255 100
3 0 1 2
4 0 1 2 0
"""


def test_hand_written_ascii_ply(tmp_path):
    p = tmp_path / "hand.ply"
    p.write_bytes(ASCII_PLY)
    c = read_cloud(p)
    np.testing.assert_array_equal(c.xyz, [[0, 0, 0], [1, 0, 0], [0, 1.25, -7]])
    assert list(c.fields) == ["red", "green", "blue", "intensity"]
    assert c.fields["red"].dtype == np.uint8 and c.fields["intensity"].dtype == np.float64
    np.testing.assert_array_equal(c.fields["green"], [0, 255, 0])
    np.testing.assert_array_equal(c.fields["intensity"], [0.5, 1e-3, 100.0])
    # a face line missing: the declared faces are checked too
    p.write_bytes(ASCII_PLY.rsplit(b"4 0 1 2 0", 1)[0])
    with _raises(p, match="truncated element 'face'"):
        read_cloud(p)


def _binary_ply_with_faces(big: bool) -> bytes:
    e = ">" if big else "<"
    fmt = "binary_big_endian" if big else "binary_little_endian"
    head = (
        f"ply\nformat {fmt} 1.0\nelement camera 2\nproperty list ushort float params\nproperty int id\n"
        "element vertex 2\nproperty double x\nproperty double y\nproperty double z\nproperty short ring\n"
        "element face 2\nproperty list uchar uint vertex_indices\nproperty float quality\nend_header\n"
    ).encode()
    cams = struct.pack(f"{e}H3fi", 3, 1, 2, 3, 7) + struct.pack(f"{e}Hi", 0, 8)
    verts = struct.pack(f"{e}dddh", 1.0, 2.0, 3.0, -5) + struct.pack(f"{e}dddh", -1.0, 0.5, 0.25, 9)
    faces = struct.pack(f"{e}B3If", 3, 0, 1, 0, 0.5) + struct.pack(f"{e}B2If", 2, 1, 0, 1.0)
    return head + cams + verts + faces


@pytest.mark.parametrize("big", [False, True])
def test_binary_ply_elements_before_and_after_vertices(tmp_path, big):
    data = _binary_ply_with_faces(big)
    p = tmp_path / "mesh.ply"
    p.write_bytes(data)
    c = read_cloud(p)
    np.testing.assert_array_equal(c.xyz, [[1, 2, 3], [-1, 0.5, 0.25]])
    assert c.fields["ring"].dtype == np.int16 and c.fields["ring"].dtype.isnative
    np.testing.assert_array_equal(c.fields["ring"], [-5, 9])
    p.write_bytes(data[:-3])  # last face cut short
    with _raises(p, where=f"byte offset {len(data) - 3}", match="truncated element 'face'"):
        read_cloud(p)


# ---------------------------------------------------------------------------------------------------------------------
# LZF


def test_lzf_hand_built_vectors():
    # literal run "abc" (ctrl 2), back reference length 9 (ctrl 7<<5, extra byte 0) distance 3 (offset byte 2),
    # literal "X"; the copy overlaps what it writes
    stream = bytes([0x02]) + b"abc" + bytes([0xE0, 0x00, 0x02, 0x00]) + b"X"
    assert lzf_decompress(stream, 13) == b"abcabcabcabcX"
    assert lzf_compress(b"abcabcabcabcX") == stream  # the greedy encoder finds exactly this parse
    # short reference: length 3 (ctrl 1<<5), distance 3
    assert lzf_decompress(bytes([0x02]) + b"xyz" + bytes([0x20, 0x02]), 6) == b"xyzxyz"
    # run-length: distance 1, length 7 + 5 + 2 = 14
    assert lzf_decompress(bytes([0x00]) + b"a" + bytes([0xE0, 0x05, 0x00]), 15) == b"a" * 15
    # far reference: 300 literals (nine runs of 32, one of 12), then distance 300 = offset 299 = 0x12B
    lits = bytes(range(256)) + bytes(range(44))
    stream = b"".join(bytes([len(lits[i : i + 32]) - 1]) + lits[i : i + 32] for i in range(0, 300, 32))
    stream += bytes([0x20 | 0x01, 0x2B])
    assert lzf_decompress(stream, 303) == lits + lits[:3]
    # the longest reference: 264 bytes (ctrl 7<<5, extra 255)
    assert lzf_decompress(bytes([0x00, 0x41, 0xE0, 0xFF, 0x00]), 265) == b"A" * 265
    assert lzf_compress(b"") == b"" and lzf_decompress(b"", 0) == b""


@pytest.mark.parametrize(
    ("stream", "size", "offset", "reason"),
    [
        (bytes([0x05]) + b"ab", 6, 0, "literal run"),
        (bytes([0x20, 0x00]), 3, 0, "before the start"),
        (bytes([0x00]) + b"a" + bytes([0xE0]), 20, 2, "back reference"),
        (bytes([0x00]) + b"a" + bytes([0x20]), 20, 2, "back reference"),
        (bytes([0x01]) + b"ab", 1, 0, "exceed"),
        (bytes([0x00]) + b"a", 2, 2, "expected 2"),
    ],
)
def test_lzf_corrupt_streams(stream, size, offset, reason):
    with pytest.raises(LZFError) as info:
        lzf_decompress(stream, size)
    assert info.value.offset == offset and reason in str(info.value)


def _repetitive(seed: int, n: int) -> bytes:
    rng = np.random.default_rng(seed)
    alphabet = rng.integers(0, 256, size=rng.integers(1, 6), dtype=np.uint8)
    out = bytearray()
    while len(out) < n:
        if rng.random() < 0.5 and out:
            start = int(rng.integers(0, len(out)))
            out += out[start : start + int(rng.integers(1, 400))]
        else:
            out += rng.choice(alphabet, size=int(rng.integers(1, 50))).tobytes()
    return bytes(out[:n])


@settings(max_examples=40, deadline=None)
@given(st.one_of(st.binary(max_size=3000), st.builds(_repetitive, st.integers(0, 2**32 - 1), st.integers(0, 20000))))
def test_lzf_identity(data):
    comp = lzf_compress(data)
    assert len(comp) <= len(data) + len(data) // 32 + 1
    assert lzf_decompress(comp, len(data)) == data


def test_lzf_long_inputs():
    rng = np.random.default_rng(5)
    block = rng.integers(0, 256, 10_000, dtype=np.uint8).tobytes()
    data = block + block + bytes(100_000) + block[:5000] * 3  # references further than 8192 must not be used
    comp = lzf_compress(data)
    assert len(comp) < len(data) // 2
    assert lzf_decompress(comp, len(data)) == data


# ---------------------------------------------------------------------------------------------------------------------
# errors


def _pcd(
    fields="x y z i",
    size="4 4 4 4",
    typ="F F F F",
    count="1 1 1 1",
    width="2",
    height="1",
    points="2",
    data="ascii",
    extra="",
    body=b"1 2 3 4\n5 6 7 8\n",
) -> bytes:
    head = f"VERSION 0.7\nFIELDS {fields}\nSIZE {size}\nTYPE {typ}\nCOUNT {count}\nWIDTH {width}\nHEIGHT {height}\n"
    head += f"{extra}VIEWPOINT 0 0 0 1 0 0 0\nPOINTS {points}\nDATA {data}\n"
    return head.encode() + body


@pytest.mark.parametrize(
    ("content", "where", "match"),
    [
        (_pcd(extra="COLOR red\n"), "COLOR", "unknown"),
        (_pcd(width="two"), "WIDTH", "'two'"),
        (_pcd(points="3"), "POINTS", "WIDTH x HEIGHT"),
        (_pcd(size="4 4 4"), "SIZE", "3 values for 4 FIELDS"),
        (_pcd(typ="F F F F1"), "TYPE", "unknown TYPE"),
        (_pcd(size="4 4 4 1"), "TYPE", "SIZE 1"),
        (_pcd(typ="F F F X"), "TYPE", "'X'"),
        (_pcd(count="1 1 1 0"), "COUNT", ">= 1"),
        (_pcd(fields="x y q i"), "FIELDS", "'z'"),
        (_pcd(fields="x y z x"), "FIELDS", "duplicate"),
        (_pcd(data="zipped"), "DATA", "unsupported"),
        (_pcd().replace(b"VERSION 0.7", b"VERSION 9"), "VERSION", "unsupported"),
        (_pcd().replace(b"VIEWPOINT 0 0 0 1 0 0 0", b"VIEWPOINT 0 0"), "VIEWPOINT", "7 numbers"),
        (_pcd().replace(b"WIDTH 2\n", b"WIDTH 2\nWIDTH 2\n"), "WIDTH", "twice"),
        (_pcd().split(b"DATA")[0], "DATA", "without a DATA line"),
        (_pcd().replace(b"TYPE F F F F\n", b""), "TYPE", "missing"),
    ],
)
def test_pcd_header_errors(tmp_path, content, where, match):
    p = tmp_path / "bad.pcd"
    p.write_bytes(content)
    with _raises(p, where=where, match=match):
        read_cloud(p)


def test_pcd_data_errors(tmp_path):
    p = tmp_path / "bad.pcd"
    head = _pcd(body=b"")
    # ascii: a bad value, a short row, a missing row (offsets of the offending line / the end)
    p.write_bytes(head + b"1 2 3 4\n5 6 seven 8\n")
    with _raises(p, where=f"byte offset {len(head) + 8}", match="'seven'"):
        read_cloud(p)
    p.write_bytes(head + b"1 2 3 4\n5 6 7\n")
    with _raises(p, where=f"byte offset {len(head) + 8}", match="row 1 has 3 values, expected 4"):
        read_cloud(p)
    p.write_bytes(head + b"1 2 3 4\n")
    with _raises(p, where=f"byte offset {len(head) + 8}", match="truncated"):
        read_cloud(p)
    # binary: 2 points x 16 bytes expected, 20 found
    bhead = _pcd(data="binary", body=b"")
    p.write_bytes(bhead + bytes(20))
    with _raises(p, where=f"byte offset {len(bhead) + 20}", match="expected 2 points x 16 bytes = 32 bytes") as info:
        read_cloud(p)
    assert "found 20" in info.value.message and f"from byte offset {len(bhead)}" in info.value.message
    # binary_compressed: short size header, wrong uncompressed size, cut data, corrupt stream
    chead = _pcd(data="binary_compressed", body=b"")
    comp = lzf_compress(bytes(32))
    for body, where, match in [
        (b"\x01\x00", f"byte offset {len(chead) + 2}", "8-byte size header"),
        (struct.pack("<II", len(comp), 31) + comp, f"byte offset {len(chead) + 4}", "uncompressed size 31"),
        (struct.pack("<II", len(comp), 32) + comp[:-1], f"byte offset {len(chead) + 8 + len(comp) - 1}", "truncated"),
        (struct.pack("<II", 2, 32) + b"\x20\x00", f"byte offset {len(chead) + 8}", "corrupt LZF"),
        (struct.pack("<II", 2, 32) + b"\x00\x00", f"byte offset {len(chead) + 10}", "corrupt LZF"),
    ]:
        p.write_bytes(chead + body)
        with _raises(p, where=where, match=match):
            read_cloud(p)


@pytest.mark.parametrize(
    ("content", "where", "match"),
    [
        (b"plx\nformat ascii 1.0\n", "byte offset 0", "not a PLY"),
        (b"ply\nformat ascii 2.0\nelement vertex 0\nend_header\n", "format", "version"),
        (b"ply\nformat zip 1.0\nend_header\n", "format", "unsupported"),
        (b"ply\nelement vertex 0\nproperty float x\nend_header\n", "format", "missing"),
        (b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n", "end_header", "without end_header"),
        (b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float128 x\nend_header\n", "property x", "float128"),
        (b"ply\nformat ascii 1.0\nelement vertex x\nend_header\n", "element vertex", "not an integer"),
        (b"ply\nformat ascii 1.0\nproperty float x\nend_header\n", "property", "before any element"),
        (b"ply\nformat ascii 1.0\nelement face 1\nend_header\n\n", "element vertex", "no vertex element"),
        (b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n1 2\n",
         "element vertex", "no z"),
        (b"ply\nformat ascii 1.0\nmaterial shiny\nend_header\n", "material", "unknown"),
        (b"ply\nformat ascii 1.0\nelement vertex 1\nproperty list uchar float x\nend_header\n", "property x", "list"),
    ],
)  # fmt: skip
def test_ply_header_errors(tmp_path, content, where, match):
    p = tmp_path / "bad.ply"
    p.write_bytes(content)
    with _raises(p, where=where, match=match):
        read_cloud(p)


def test_ply_data_errors(tmp_path):
    p = tmp_path / "bad.ply"
    cloud = _random_cloud(3, 10, [("intensity", "f4", 1)])
    data = write_cloud(p, cloud, format="binary_little_endian").read_bytes()
    head = data.index(b"end_header\n") + len(b"end_header\n")
    p.write_bytes(data[:-5])  # 10 vertices x 16 bytes expected, 155 found
    with _raises(p, where=f"byte offset {len(data) - 5}", match="expected 10 records = 160 bytes") as info:
        read_cloud(p)
    assert f"from byte offset {head}" in info.value.message and "found 155" in info.value.message
    data = write_cloud(p, cloud, format="ascii").read_bytes()
    cut = b"\n".join(data.split(b"\n")[:-2]) + b"\n"  # 9 of 10 vertex lines
    p.write_bytes(cut)
    with _raises(p, where=f"byte offset {len(cut)}", match="found 9"):
        read_cloud(p)
    hdr = b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
    p.write_bytes(hdr + b"1 2 3\n4 five 6\n")
    with _raises(p, where=f"byte offset {len(hdr) + 6}", match="'five'"):
        read_cloud(p)
    p.write_bytes(hdr.replace(b"float z", b"uchar z") + b"1 2 3\n4 5 300\n")
    with _raises(p, where=f"byte offset {len(hdr) + 6}", match="'300' is not a valid uint8"):
        read_cloud(p)
    p.write_bytes(hdr + b"1 2 3\n4 1e39 6\n")  # finite but beyond float32: not silently inf
    with _raises(p, where=f"byte offset {len(hdr) + 6}", match="'1e39' is not a valid float32"):
        read_cloud(p)


def test_kitti_and_npy_errors(tmp_path):
    p = tmp_path / "scan.bin"
    p.write_bytes(bytes(16 * 3 + 5))
    with _raises(p, where="byte offset 48", match="file size 53 is not a multiple of 16"):
        read_cloud(p)
    q = tmp_path / "a.npy"
    np.save(q, np.zeros((10, 4), np.float32))
    data = q.read_bytes()
    q.write_bytes(data[:-7])
    with _raises(q, where=f"byte offset {len(data) - 7}", match="needs 160 bytes") as info:
        read_cloud(q)
    assert "found 153" in info.value.message
    np.save(q, np.zeros((10, 2)))
    with _raises(q, where="shape", match="(10, 2)"):
        read_cloud(q)
    np.save(q, np.zeros(4, dtype=[("x", "f4"), ("y", "f4")]))
    with _raises(q, where="dtype", match="no z"):
        read_cloud(q)
    np.save(q, np.array([{"a": 1}], dtype=object), allow_pickle=True)
    with _raises(q, where="header", match="object"):
        read_cloud(q)
    q.write_bytes(b"\x93NUMPY garbage")
    with _raises(q, where="header"):
        read_cloud(q)


_FUZZ_CLOUD = _random_cloud(7, 12, [("intensity", "f4", 1), ("ring", "u2", 1)])
_FUZZ_CASES = [(".pcd", f) for f in ("ascii", "binary", "binary_compressed")]
_FUZZ_CASES += [(".ply", f) for f in ("ascii", "binary_big_endian")] + [(".npy", None), (".bin", None)]


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    case=st.sampled_from(_FUZZ_CASES),
    cut=st.floats(0.0, 1.0),
    edits=st.lists(st.tuples(st.floats(0.0, 1.0), st.integers(0, 255)), max_size=3),
)
def test_damaged_files_raise_only_cloud_file_error(tmp_path, case, cut, edits):
    suffix, fmt = case
    p = write_cloud(tmp_path / f"fuzz{suffix}", _FUZZ_CLOUD, format=fmt)
    data = bytearray(p.read_bytes())
    for where, value in edits:
        data[int(where * (len(data) - 1))] = value
    p.write_bytes(bytes(data[: max(1, int(cut * len(data)))] if cut < 0.5 else data))
    try:
        c = read_cloud(p)
    except CloudFileError as e:
        assert str(p) in str(e)
    else:
        assert c.xyz.shape[1] == 3


def test_file_and_write_errors(tmp_path):
    with _raises(tmp_path / "missing.pcd", where="file", match="no such file"):
        read_cloud(tmp_path / "missing.pcd")
    d = tmp_path / "dir.ply"
    d.mkdir()
    with _raises(d, where="file"):
        read_cloud(d)
    with _raises(tmp_path / "c.xyz", where="suffix"):
        read_cloud(tmp_path / "c.xyz")
    cloud = _random_cloud(0, 4, [("stamp", "u8", 1)])
    with _raises(tmp_path / "c.ply", where="field 'stamp'", match="no PLY type"):
        write_cloud(tmp_path / "c.ply", cloud)
    with _raises(tmp_path / "c.pcd", where="format"):
        write_cloud(tmp_path / "c.pcd", cloud, format="lzf")
    with _raises(tmp_path / "c.npy", where="format"):
        write_cloud(tmp_path / "c.npy", cloud, format="binary")
    bad = PointCloud(np.zeros((2, 3), np.float32), {"my field": np.zeros(2)})
    with _raises(tmp_path / "c.pcd", where="field 'my field'"):
        write_cloud(tmp_path / "c.pcd", bad)
    vec = PointCloud(np.zeros((2, 3), np.float32), {"normal": np.zeros((2, 3), np.float32)})
    with _raises(tmp_path / "c.ply", where="field 'normal'", match="shape"):
        write_cloud(tmp_path / "c.ply", vec)
    assert not list(tmp_path.glob("c.*"))


# ---------------------------------------------------------------------------------------------------------------------
# Open3D reads what we write (skipped where open3d is not installed)


@pytest.mark.parametrize(
    ("name", "fmt"),
    [
        ("b.pcd", "binary"),
        ("a.pcd", "ascii"),
        ("c.pcd", "binary_compressed"),
        ("le.ply", "binary_little_endian"),
        ("be.ply", "binary_big_endian"),
        ("a.ply", "ascii"),
    ],
)
def test_open3d_reads_our_files(tmp_path, name, fmt):
    o3d = pytest.importorskip("open3d")
    rng = np.random.default_rng(11)
    cloud = PointCloud(rng.normal(0, 20, (500, 3)).astype(np.float32), {"intensity": rng.random(500, np.float32)})
    p = write_cloud(tmp_path / name, cloud, format=fmt)
    pc = o3d.io.read_point_cloud(str(p))
    got = np.asarray(pc.points)
    assert got.shape == (500, 3)
    np.testing.assert_array_equal(got.astype(np.float32), cloud.xyz)


@pytest.mark.parametrize(
    ("name", "kwargs"),
    [("c.pcd", {"compressed": True}), ("b.pcd", {}), ("a.pcd", {"write_ascii": True}), ("b.ply", {})],
)
def test_we_read_open3d_files(tmp_path, name, kwargs):
    o3d = pytest.importorskip("open3d")
    rng = np.random.default_rng(12)
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(rng.normal(0, 20, (700, 3))))
    pc.normals = o3d.utility.Vector3dVector(rng.normal(0, 1, (700, 3)))
    pc.colors = o3d.utility.Vector3dVector(rng.random((700, 3)))
    p = tmp_path / name
    assert o3d.io.write_point_cloud(str(p), pc, **kwargs)
    ref = o3d.io.read_point_cloud(str(p))  # what Open3D itself reads back from its file
    c = read_cloud(p)
    assert len(c) == 700
    if name.endswith(".pcd"):
        np.testing.assert_array_equal(c.xyz, np.asarray(ref.points).astype(np.float32))
        normals = np.stack([c.fields[f"normal_{a}"] for a in "xyz"], axis=1)
        bits = c.fields["rgb"].view(np.uint32)
        rgb = np.stack([(bits >> 16) & 0xFF, (bits >> 8) & 0xFF, bits & 0xFF], axis=1)
    else:
        np.testing.assert_array_equal(c.xyz, np.asarray(pc.points).astype(np.float32))
        normals = np.stack([c.fields[f"n{a}"] for a in "xyz"], axis=1)
        rgb = np.stack([c.fields[k] for k in ("red", "green", "blue")], axis=1)
    np.testing.assert_allclose(normals, np.asarray(ref.normals), rtol=0, atol=1e-6)
    np.testing.assert_array_equal(rgb, np.round(np.asarray(ref.colors) * 255).astype(int))
