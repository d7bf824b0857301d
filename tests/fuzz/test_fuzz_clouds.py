"""Fuzz targets: point cloud files (PCD, PLY, KITTI .bin, .npy) through ``read_cloud``."""

from __future__ import annotations

import io
import struct
import tracemalloc

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from lidarnav.errors import CloudFileError
from lidarnav.io.pointcloud_io import read_cloud, write_cloud
from lidarnav.pointcloud import PointCloud

from .harness import TIME_LIMIT_S, fuzz_settings, inputs, run_reader, time_limit


def _cloud(n=5, extra=True) -> PointCloud:
    rng = np.random.default_rng(0)
    fields = {"intensity": rng.random(n).astype(np.float32)}
    if extra:
        fields["ring"] = np.arange(n, dtype=np.uint16)
        fields["normal"] = rng.random((n, 2)).astype(np.float64)
    return PointCloud(rng.normal(size=(n, 3)).astype(np.float32), fields)


def _seeds(tmp_path_factory, suffix: str, formats) -> list[bytes]:
    d = tmp_path_factory.mktemp(f"seed{suffix[1:]}")
    out = []
    for k, fmt in enumerate(formats):
        c = _cloud(extra=suffix in (".pcd", ".npy"))
        if suffix == ".ply":
            c = PointCloud(c.xyz, {"intensity": c.fields["intensity"], "ring": np.arange(5, dtype=np.uint16)})
        p = write_cloud(d / f"s{k}{suffix}", c, format=fmt)
        back = read_cloud(p)  # the seeds are valid, and the reader still reads them right
        assert np.array_equal(back.xyz, c.xyz) and set(back.fields) == set(c.fields)
        out.append(p.read_bytes())
    return out


def _well_formed(cloud) -> None:
    assert isinstance(cloud, PointCloud)
    assert cloud.xyz.dtype == np.float32 and cloud.xyz.ndim == 2 and cloud.xyz.shape[1] == 3
    for v in cloud.fields.values():
        assert v.shape[0] == cloud.xyz.shape[0]


PCD_TOKENS = (b"FIELDS", b"SIZE", b"TYPE", b"COUNT", b"WIDTH", b"HEIGHT", b"POINTS", b"DATA", b"ascii", b"binary",
              b"binary_compressed", b"F", b"U", b"I", b"_", b"x", b"_pad0", b"VIEWPOINT", b"VERSION", b"rgb")
PLY_TOKENS = (b"ply", b"format", b"element", b"property", b"list", b"uchar", b"int", b"float", b"double", b"vertex",
              b"face", b"end_header", b"binary_big_endian", b"binary_little_endian", b"ascii", b"comment", b"x")
NPY_TOKENS = (b"'descr'", b"'<f4'", b"'|O'", b"'<U3'", b"'S5'", b"'<M8[s]'", b"'V8'", b"'fortran_order'", b"True",
              b"'shape'", b"()", b"(1000000000000, 3)", b"(-1, 3)", b"[('x', '<f4')]", b"(3,)", b"\x93NUMPY\x02\x00")


@pytest.fixture(scope="module")
def pcd_seeds(tmp_path_factory):
    return _seeds(tmp_path_factory, ".pcd", ("ascii", "binary", "binary_compressed"))


@pytest.fixture(scope="module")
def ply_seeds(tmp_path_factory):
    seeds = _seeds(tmp_path_factory, ".ply", ("ascii", "binary_little_endian", "binary_big_endian"))
    # a face element with a list property after the vertices (skipped but walked)
    face = (b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
            b"property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
            + np.arange(9, dtype="<f4").tobytes() + b"\x03" + np.arange(3, dtype="<i4").tobytes())
    face_ascii = (b"ply\nformat ascii 1.0\nelement face 1\nproperty list uchar int vertex_indices\nelement vertex 2\n"
                  b"property float x\nproperty float y\nproperty double z\nend_header\n3 0 1 2\n1 2 3\n4 5 6\n")
    for k, blob in enumerate((face, face_ascii)):  # valid, and compiles the list walker before any time limit
        p = tmp_path_factory.mktemp("seedface") / f"f{k}.ply"
        p.write_bytes(blob)
        assert len(read_cloud(p)) in (2, 3)
    return [*seeds, face, face_ascii]


@pytest.fixture(scope="module")
def bin_seeds(tmp_path_factory):
    return _seeds(tmp_path_factory, ".bin", (None,))


@pytest.fixture(scope="module")
def npy_seeds(tmp_path_factory):
    seeds = _seeds(tmp_path_factory, ".npy", (None,))
    for arr in (np.arange(12, dtype=np.float32).reshape(4, 3), np.arange(20, dtype=np.float64).reshape(4, 5),
                np.asfortranarray(np.arange(12, dtype=np.int16).reshape(4, 3))):
        b = io.BytesIO()
        np.save(b, arr, allow_pickle=False)
        seeds.append(b.getvalue())
    return seeds


def _target(name, suffix, fixture, tokens, ci):
    @fuzz_settings(ci)
    @given(st.data())
    def test(request, tmp_path, data):
        seeds = request.getfixturevalue(fixture)
        blob = data.draw(inputs(seeds, tokens), label="file bytes")
        run_reader(name, read_cloud, tmp_path / f"fuzz{suffix}", blob, _well_formed)

    test.__name__ = f"test_fuzz_{name}"
    return test


test_fuzz_pcd = _target("pcd", ".pcd", "pcd_seeds", PCD_TOKENS, 100)
test_fuzz_ply = _target("ply", ".ply", "ply_seeds", PLY_TOKENS, 100)
test_fuzz_kitti_bin = _target("kitti_bin", ".bin", "bin_seeds", (), 40)
test_fuzz_npy = _target("npy", ".npy", "npy_seeds", NPY_TOKENS, 100)


# ---------------------------------------------------------------------------------------------------------------------
# header-claimed sizes: refused quickly, before allocating

HUGE = 10**12


def _pcd(header_lines: list[str], body: bytes = b"") -> bytes:
    return ("\n".join(header_lines) + "\n").encode() + body


_PCD_HEAD = ["VERSION 0.7", "FIELDS x y z", "SIZE 4 4 4", "TYPE F F F", "COUNT 1 1 1"]

HUGE_CLAIMS = {
    "pcd_points_binary": (".pcd", _pcd([*_PCD_HEAD, f"WIDTH {HUGE}", "HEIGHT 1", f"POINTS {HUGE}", "DATA binary"],
                                       b"\0" * 24)),
    "pcd_points_ascii": (".pcd", _pcd([*_PCD_HEAD, f"WIDTH {HUGE}", "HEIGHT 1", f"POINTS {HUGE}", "DATA ascii"],
                                      b"1 2 3\n")),
    "pcd_points_compressed": (
        ".pcd",
        _pcd([*_PCD_HEAD, "WIDTH 100000000", "HEIGHT 1", "POINTS 100000000", "DATA binary_compressed"],
             struct.pack("<II", 4, 1_200_000_000) + b"\0" * 4),
    ),
    "pcd_width_x_height": (".pcd", _pcd([*_PCD_HEAD, f"WIDTH {HUGE}", f"HEIGHT {HUGE}", "DATA binary"], b"\0" * 12)),
    "pcd_count": (".pcd", _pcd(["FIELDS x y z n", "SIZE 4 4 4 4", "TYPE F F F F", f"COUNT 1 1 1 {HUGE}", "WIDTH 1",
                                "HEIGHT 1", "POINTS 1", "DATA binary"], b"\0" * 16)),
    "ply_vertex_binary": (".ply", f"ply\nformat binary_little_endian 1.0\nelement vertex {HUGE}\nproperty float x\n"
                                  "property float y\nproperty float z\nend_header\n".encode() + b"\0" * 12),
    "ply_vertex_ascii": (".ply", f"ply\nformat ascii 1.0\nelement vertex {HUGE}\nproperty float x\nproperty float y\n"
                                 "property float z\nend_header\n1 2 3\n".encode()),
    "ply_face_list": (".ply", b"ply\nformat binary_little_endian 1.0\nelement face " + str(HUGE).encode()
                      + b"\nproperty list uint int idx\nelement vertex 1\nproperty float x\nproperty float y\n"
                      b"property float z\nend_header\n" + struct.pack("<I", 4_000_000_000) + b"\0" * 12),
    "ply_face_list_u64": (".ply", b"ply\nformat binary_big_endian 1.0\nelement face 2\n"
                          b"property list uint32 double idx\nelement vertex 1\nproperty float x\nproperty float y\n"
                          b"property float z\nend_header\n" + b"\xff" * 4 + b"\0" * 12),
    "npy_shape": (
        ".npy",
        b"\x93NUMPY\x01\x00v\x00{'descr': '<f4', 'fortran_order': False, 'shape': (1000000000000, 3), }".ljust(127)
        + b"\n" + b"\0" * 12,
    ),
}


@pytest.mark.parametrize("case", sorted(HUGE_CLAIMS))
def test_huge_claimed_size_refused_before_allocating(tmp_path, case, pcd_seeds, ply_seeds, npy_seeds):
    suffix, blob = HUGE_CLAIMS[case]
    p = tmp_path / f"huge{suffix}"
    p.write_bytes(blob)
    tracemalloc.start()
    try:
        with pytest.raises(CloudFileError) as ei, time_limit(TIME_LIMIT_S, case):
            read_cloud(p)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert str(p) in str(ei.value)
    assert peak < 32 * 2**20, f"{case}: {peak / 2**20:.0f} MB allocated before refusing"
