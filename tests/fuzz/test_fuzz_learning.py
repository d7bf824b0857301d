"""Fuzz targets: demonstration shards (``.npz``) and IL weights files (``best.pt`` + ``best.json``, checkpoints)."""

from __future__ import annotations

import io
import json
import random
import tracemalloc
import zipfile

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from lidarnav.errors import CheckpointError
from lidarnav.learning.dataset import read_shard, shard_bytes, synthetic_tour

from .harness import ODD_VALUES, TIME_LIMIT_S, doc_inputs, fuzz_settings, inputs, mutate_tree, run_reader, time_limit

# ---------------------------------------------------------------------------------------------------------------------
# shards


def _npy(arr: np.ndarray) -> bytes:
    b = io.BytesIO()
    np.lib.format.write_array(b, np.asanyarray(arr), allow_pickle=False)
    return b.getvalue()


def _npy_header(descr: str, shape: tuple, body: bytes = b"") -> bytes:
    head = f"{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape!r}, }}".encode()
    head = head.ljust(((len(head) + 11) // 64 + 1) * 64 - 11) + b"\n"
    return b"\x93NUMPY\x01\x00" + len(head).to_bytes(2, "little") + head + body


def _zip(members: dict[str, bytes], deflate: bool = False) -> bytes:
    buf = io.BytesIO()
    method = zipfile.ZIP_DEFLATED if deflate else zipfile.ZIP_STORED
    with zipfile.ZipFile(buf, "w", compression=method) as zf:
        for name, data in members.items():
            zf.writestr(zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0)), data, compress_type=method)
    return buf.getvalue()


def _members(blob: bytes) -> dict[str, bytes]:
    with zipfile.ZipFile(io.BytesIO(blob)) as zf:
        return {i.filename: zf.read(i) for i in zf.infolist()}


_SHARD_N = 2
_ODD_ARRAYS = (
    np.zeros(0, np.float32), np.zeros((_SHARD_N, 3), np.float64), np.zeros((_SHARD_N, 3), np.float32),
    np.zeros(_SHARD_N, np.int64), np.array("text"), np.array(["a", "b"]), np.array(7), np.array([1, 2]),
    np.array(1.5), np.array([[1.0, 2.0, 3.0]]), np.array(np.nan), np.full((_SHARD_N, 3), np.nan, np.float32),
    np.array('{"a": 1}'), np.array("[1, 2]"), np.array("null"), np.zeros((3, 3)), np.zeros((_SHARD_N, 2), np.float32),
    np.zeros((_SHARD_N + 1,), np.int32), np.array(True), np.zeros(_SHARD_N, "M8[s]"), np.zeros((2, 2), "c8"),
)
_ODD_MEMBERS = (
    _npy_header("<f4", (10**12, 1080, 3)), _npy_header("<f4", (10**12, 3)), _npy_header("<i4", (10**12,)),
    _npy_header("|O", (2,)), _npy_header("<f4", (-1, 3)), b"", b"\x93NUMPY\x03\x00", b"garbage",
)


@st.composite
def shard_blobs(draw, seeds: list[bytes]):
    """A seed shard rebuilt with member-level damage: members dropped, renamed, swapped for odd arrays or for
    headers that claim huge shapes; then (sometimes) byte-level damage of the zip."""
    rng = random.Random(draw(st.integers(0, 2**64 - 1)))
    members = _members(rng.choice(seeds))
    for _ in range(rng.randint(1, 3)):
        name = rng.choice(sorted(members))
        op = rng.choice(("odd_array", "odd_array", "odd_member", "drop", "rename", "extra", "meta"))
        if op == "odd_array":
            members[name] = _npy(rng.choice(_ODD_ARRAYS))
        elif op == "odd_member":
            members[name] = rng.choice(_ODD_MEMBERS)
        elif op == "drop":
            members.pop(name)
        elif op == "rename":
            members[rng.choice(("x.npy", "aug.npy", "cmd_exec.npy", "notes.txt", "merged.npy"))] = members.pop(name)
        elif op == "extra":
            members[rng.choice(("aug.npy", "extra.npy", "dir/"))] = _npy(rng.choice(_ODD_ARRAYS))
        else:
            meta = mutate_tree({"closed": True, "legs_ok": 6, "episode": 0}, rng)
            try:
                text = json.dumps(meta)
            except (TypeError, ValueError):
                text = "{"
            members["meta_json.npy"] = _npy(np.array(text))
        if not members:
            break
    blob = _zip(members, deflate=rng.random() < 0.3)
    if rng.random() < 0.3:
        from .harness import INTERESTING, mutate

        blob = mutate(blob, rng, INTERESTING, 2)
    return blob


@pytest.fixture(scope="module")
def shard_seeds(tmp_path_factory):
    arrays, meta = synthetic_tour(_SHARD_N, n_segments=2, seed=1)
    seeds = [shard_bytes(arrays, meta), shard_bytes(arrays, meta, compress=True)]
    d = tmp_path_factory.mktemp("shards")
    for k, blob in enumerate(seeds):
        (d / f"{k}.npz").write_bytes(blob)
        back = read_shard(d / f"{k}.npz")
        assert np.array_equal(back["cloud"], arrays["cloud"]) and back["meta"]["world_seed"] == 1
    return seeds


def _well_formed_shard(s) -> None:
    assert isinstance(s, dict) and "meta" in s
    n = s["cmd"].shape[0]
    assert all(v.shape[0] == n for k, v in s.items() if k != "meta")


@fuzz_settings(100)
@given(data=st.data(), how=st.sampled_from(["bytes", "members", "members"]))
def test_fuzz_shard(tmp_path, shard_seeds, data, how):
    if how == "bytes":
        blob = data.draw(inputs(shard_seeds, max_random=256), label="file bytes")
    else:
        blob = data.draw(shard_blobs(shard_seeds), label="file bytes")
    run_reader("shard", read_shard, tmp_path / "fuzz.npz", blob, _well_formed_shard)


@pytest.mark.parametrize("shape", [(10**12, 1080, 3), (50_000_000, 1080, 3)])
def test_shard_claiming_huge_arrays_refused_before_allocating(tmp_path, shard_seeds, shape):
    """Every per-sample member claims ``shape[0]`` rows (consistent, so the schema check passes): the claims exceed
    what the members hold, and the shard is refused without allocating them."""
    members = _members(shard_seeds[0])
    from lidarnav.learning.dataset import OPTIONAL_FIELDS, SAMPLE_FIELDS

    specs = {**SAMPLE_FIELDS, **OPTIONAL_FIELDS}
    for name in list(members):
        key = name[:-4]
        if key in specs:
            dt, tail = specs[key]
            members[name] = _npy_header(dt.str, (shape[0], *tail), b"\0" * 64)
    p = tmp_path / "huge.npz"
    p.write_bytes(_zip(members))
    tracemalloc.start()
    try:
        with pytest.raises(CheckpointError) as ei, time_limit(TIME_LIMIT_S, "huge shard"):
            read_shard(p)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert str(p) in str(ei.value)
    assert peak < 64 * 2**20, f"{peak / 2**20:.0f} MB allocated before refusing"


# ---------------------------------------------------------------------------------------------------------------------
# weights


@pytest.fixture(scope="module")
def weights_seeds(tmp_path_factory):
    import torch

    from lidarnav.learning.models import build_model
    from lidarnav.learning.train_il import CHECKPOINT_FORMAT, WEIGHTS_FORMAT, load_weights

    model = build_model("pfeiffer", "compact", channels=4, fc=(8,), n_beams=72, feature_length=2)
    mcfg = model.config.model_dump(mode="json")
    buf = io.BytesIO()
    torch.save(model.state_dict(), buf)
    pt = buf.getvalue()
    meta = {"format": WEIGHTS_FORMAT, "model_kind": "pfeiffer", "model_config": mcfg, "epoch": 1}
    buf = io.BytesIO()
    torch.save({"format": CHECKPOINT_FORMAT, "model_state": model.state_dict(), "model_config": mcfg,
                "epochs_done": 1}, buf)
    ckpt = buf.getvalue()
    d = tmp_path_factory.mktemp("weights")
    (d / "best.pt").write_bytes(pt)
    (d / "best.json").write_text(json.dumps(meta))
    (d / "last.pt").write_bytes(ckpt)
    for name in ("best.pt", "last.pt"):
        m, _ = load_weights(d / name)
        assert m.config.channels == 4
    # the first build of the other architecture (and torch's first meta-device build) is slow: not under the limit
    nav = build_model("navcnn", "compact").config.model_dump(mode="json")
    (d / "best.json").write_text(json.dumps({**meta, "model_kind": "navcnn", "model_config": nav}))
    with pytest.raises(CheckpointError, match="does not fit"):
        load_weights(d / "best.pt")
    return {"pt": pt, "meta": meta, "ckpt": ckpt}


WEIGHT_VALUES = (*ODD_VALUES, "navcnn", "pfeiffer", 4, 8, 72, 10**9, [8], [10**6, 10**6], {"kind": "pfeiffer"})


@fuzz_settings(80)
@given(data=st.data(), what=st.sampled_from(["pt", "meta", "meta", "ckpt"]))
def test_fuzz_weights(tmp_path, weights_seeds, data, what):
    from lidarnav.learning.train_il import load_weights

    pt, meta, ckpt = weights_seeds["pt"], weights_seeds["meta"], weights_seeds["ckpt"]
    target = tmp_path / ("last.pt" if what == "ckpt" else "best.pt")
    if what == "pt":
        (tmp_path / "best.json").write_text(json.dumps(meta))
        blob = data.draw(inputs([pt], max_random=256), label="pt bytes")
    elif what == "ckpt":
        blob = data.draw(inputs([ckpt], max_random=256), label="checkpoint bytes")
    else:
        (tmp_path / "best.json").write_bytes(data.draw(doc_inputs([meta], "json", WEIGHT_VALUES), label="json"))
        blob = pt

    def check(out):
        model, m = out
        assert isinstance(m, dict) and hasattr(model, "config")

    run_reader("weights", load_weights, target, blob, check, name_path=[target, tmp_path / "best.json"])
