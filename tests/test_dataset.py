"""Demonstration shards, manifest, open_dataset, behaviours, seeds and the (in-process) collector."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lidarnav.errors import CheckpointError, ConfigError
from lidarnav.geometry import Pose2, relative_target
from lidarnav.learning import collect as C
from lidarnav.learning.dataset import (
    BEHAVIOURS,
    SAMPLE_FIELDS,
    SCHEMA_VERSION,
    DatasetUnion,
    Manifest,
    ShardEntry,
    open_dataset,
    quantise_behaviour,
    read_shard,
    relative_targets,
    synthetic_tour,
    write_shard,
)


def _dataset(tmp_path, n_shards=3, n=20, split="train"):
    man = Manifest()
    for i in range(n_shards):
        arrays, meta = synthetic_tour(n, seed=i, episode=i)
        info = write_shard(tmp_path / f"s{i}.npz", arrays, meta)
        man.upsert(ShardEntry(file=f"s{i}.npz", kind="synthetic", seed=i, split=split, episode=i, **info))
    man.save(tmp_path)
    return man


@pytest.mark.parametrize("compress", [False, True])
def test_shard_round_trip(tmp_path, compress):
    arrays, meta = synthetic_tour(25, seed=3)
    info = write_shard(tmp_path / "a.npz", arrays, meta, compress=compress)
    got = read_shard(tmp_path / "a.npz")
    assert info["samples"] == 25
    for k in SAMPLE_FIELDS:
        assert got[k].dtype == arrays[k].dtype and np.array_equal(got[k], arrays[k]), k
    assert got["meta"]["world_kind"] == "synthetic" and got["meta"]["closed"] is True
    assert np.array_equal(got["meta"]["waypoints"], meta["waypoints"])


@pytest.mark.parametrize(
    "field,bad,msg",
    [
        ("cloud", lambda a: a.astype(np.float64), "dtype"),
        ("scan", lambda a: a[:, :100], "shape"),
        ("cmd", lambda a: a[:-1], "rows"),
        ("target_gt", lambda a: np.where(np.arange(a.size).reshape(a.shape) == 0, np.nan, a).astype(np.float32), "NaN"),
    ],
)
def test_write_refuses_bad_arrays(tmp_path, field, bad, msg):
    arrays, meta = synthetic_tour(10)
    arrays[field] = bad(arrays[field])
    with pytest.raises(CheckpointError, match=msg) as ei:
        write_shard(tmp_path / "x.npz", arrays, meta)
    assert field in str(ei.value)
    assert not (tmp_path / "x.npz").exists()


def test_missing_field_named(tmp_path):
    arrays, meta = synthetic_tour(10)
    del arrays["behaviour"]
    with pytest.raises(CheckpointError, match="behaviour"):
        write_shard(tmp_path / "x.npz", arrays, meta)


@pytest.mark.parametrize("cut", [0.3, 0.9, 0.999])
def test_truncated_shard_named(tmp_path, cut):
    arrays, meta = synthetic_tour(10)
    p = tmp_path / "t.npz"
    write_shard(p, arrays, meta)
    data = p.read_bytes()
    p.write_bytes(data[: int(len(data) * cut)])
    with pytest.raises(CheckpointError, match="t.npz") as ei:
        read_shard(p)
    assert "truncated" in str(ei.value)


def test_foreign_and_old_shards(tmp_path):
    np.savez(tmp_path / "foreign.npz", x=np.zeros(3))
    with pytest.raises(CheckpointError, match="not a lidarnav demonstration shard"):
        read_shard(tmp_path / "foreign.npz")
    arrays, meta = synthetic_tour(5)
    write_shard(tmp_path / "old.npz", arrays, meta)
    with np.load(tmp_path / "old.npz") as z:
        d = dict(z)
    d["schema_version"] = np.array(SCHEMA_VERSION + 1)
    np.savez(tmp_path / "old.npz", **d)
    with pytest.raises(CheckpointError, match=f"schema_version {SCHEMA_VERSION + 1}"):
        read_shard(tmp_path / "old.npz")
    with pytest.raises(CheckpointError, match="not found"):
        read_shard(tmp_path / "none.npz")


def test_open_dataset_skips_bad_shards(tmp_path):
    _dataset(tmp_path, 4, 20)
    # s1 truncated, s2 modified in place (sha differs), an unlisted shard beside them
    b = (tmp_path / "s1.npz").read_bytes()
    (tmp_path / "s1.npz").write_bytes(b[: len(b) // 2])
    arrays, meta = synthetic_tour(20, seed=9)
    write_shard(tmp_path / "s2.npz", arrays, meta)
    write_shard(tmp_path / "stray.npz", arrays, meta)
    ds = open_dataset(tmp_path)
    assert len(ds) == 40 and [s.file for s in ds.shards] == ["s0.npz", "s3.npz"]
    reasons = dict(ds.skipped)
    assert set(reasons) == {"s1.npz", "s2.npz", "stray.npz"}
    assert "sha256" in reasons["s1.npz"] and "sha256" in reasons["s2.npz"] and "not in manifest" in reasons["stray.npz"]
    a = ds.arrays(["cmd", "episode", "aug"])
    assert a["cmd"].shape == (40, 2) and a["aug"].tolist() == [0] * 40
    assert sorted(set(a["episode"].tolist())) == [0, 3]
    # without the sha check the truncated one is still refused, by its structure
    ds2 = open_dataset(tmp_path, verify=False)
    assert "s1.npz" in dict(ds2.skipped) and "s2.npz" not in dict(ds2.skipped)


def test_open_dataset_split_and_unknown_field(tmp_path):
    man = _dataset(tmp_path, 2, 10, split="train")
    arrays, meta = synthetic_tour(7, seed=5)
    info = write_shard(tmp_path / "t.npz", arrays, meta)
    man.upsert(ShardEntry(file="t.npz", kind="synthetic", seed=5, split="test", episode=9, **info))
    man.save(tmp_path)
    assert len(open_dataset(tmp_path, "train")) == 20 and len(open_dataset(tmp_path, "test")) == 7
    assert json.loads((tmp_path / "manifest.json").read_text())["counts"]["per_split"] == {"train": 20, "test": 7}
    with pytest.raises(CheckpointError, match="unknown field 'lidar'"):
        open_dataset(tmp_path).arrays(["lidar"])


def test_arrays_fill_one_allocation_and_views(tmp_path):
    """Fields read shard by shard into one array (or the caller's view) equal the shards concatenated; a union
    renumbers episodes apart; a wrong ``out`` and a shard shorter than its manifest entry are named."""
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    _dataset(tmp_path / "a", 3, 11)
    _dataset(tmp_path / "b", 2, 7)
    a, b = open_dataset(tmp_path / "a"), open_dataset(tmp_path / "b")
    want = {f: np.concatenate([read_shard(tmp_path / "a" / s.file)[f] for s in a.shards]) for f in SAMPLE_FIELDS}
    got = a.arrays()
    for f in SAMPLE_FIELDS:
        assert got[f].dtype == SAMPLE_FIELDS[f][0] and np.array_equal(got[f], want[f]), f
    u = DatasetUnion([a, b])
    wide = np.full((len(u), SAMPLE_FIELDS["cloud"][1][0] + 5, 3), 7.0, np.float32)
    r = u.arrays(["cloud", "episode", "cmd"], out={"cloud": wide[:, :-5]})
    assert r["cloud"].base is wide and np.all(wide[:, -5:] == 7.0)
    assert np.array_equal(wide[:33, :-5], want["cloud"]) and np.array_equal(r["cmd"][:33], want["cmd"])
    ep = r["episode"]
    assert np.array_equal(ep[:33], want["episode"]) and ep[33:].min() == want["episode"].max() + 1
    assert np.array_equal(ep[33:] - ep[33:].min(), b.arrays(["episode"])["episode"])
    with pytest.raises(ConfigError, match=r"out\['cmd'\] is float64"):
        a.arrays(["cmd"], out={"cmd": np.zeros((len(a), 2), np.float64)})
    with pytest.raises(ConfigError, match=r"out\['cmd'\] is float32\(32, 2\)"):
        a.arrays(["cmd"], out={"cmd": np.zeros((len(a) - 1, 2), np.float32)})
    a.shards[1] = a.shards[1].model_copy(update={"samples": 12})  # a manifest that lies about a shard
    with pytest.raises(CheckpointError, match="s1.npz: field 'cmd' has 11 samples, the manifest says 12"):
        a.arrays(["cmd"])


@pytest.mark.parametrize(
    "text,msg",
    [(None, "no manifest"), ("{not json", "unreadable"), ('{"schema_version": 99}', "schema_version 99")],
)
def test_manifest_errors(tmp_path, text, msg):
    if text is not None:
        (tmp_path / "manifest.json").write_text(text)
    with pytest.raises(CheckpointError, match=msg):
        open_dataset(tmp_path)


def test_manifest_field_error_named(tmp_path):
    bad = {
        "schema_version": SCHEMA_VERSION,
        "shards": [{"file": "a.npz", "kind": "x", "seed": 0, "samples": -1, "bytes": 1, "sha256": "0"}],
    }
    (tmp_path / "manifest.json").write_text(json.dumps(bad))
    with pytest.raises(CheckpointError, match="shards.0.samples"):
        Manifest.load(tmp_path)


@pytest.mark.parametrize(
    "v,w,expected",
    [
        (0.4, 0.0, "forward"),
        (0.4, 0.3, "turn_left"),
        (0.1, -0.5, "turn_right"),
        (0.0, 0.0, "stop"),
        (0.0, 1.0, "turn_left"),
        (-0.2, 0.0, "stop"),
        (0.3, 0.19, "forward"),
    ],
)
def test_quantise_behaviour(v, w, expected):
    assert BEHAVIOURS[int(quantise_behaviour(np.array([[v, w]]))[0])] == expected


@settings(max_examples=60, deadline=None)
@given(
    st.floats(-50, 50),
    st.floats(-50, 50),
    st.floats(-math.pi, math.pi),
    st.floats(-50, 50),
    st.floats(-50, 50),
    st.floats(-math.pi, math.pi),
)
def test_relative_targets_match_eq2(x, y, th, gx, gy, gth):
    got = relative_targets(np.array([[x, y, th]]), np.array([gx, gy, gth]))[0]
    ref = relative_target(Pose2(x, y, th), Pose2(gx, gy, gth))
    assert np.allclose(got[:2], ref[:2], atol=1e-9)
    assert abs((got[2] - ref[2] + math.pi) % (2 * math.pi) - math.pi) < 1e-9


@settings(max_examples=80, deadline=None)
@given(st.integers(0, 999), st.integers(0, 999_999), st.integers(0, 999), st.integers(0, 999_999))
def test_train_and_test_seeds_disjoint(s1, i1, s2, i2):
    tr, te = C.world_seed(s1, i1, "train"), C.world_seed(s2, i2, "test")
    assert C.is_training_seed(tr) and not C.is_training_seed(te) and tr != te
    assert te == C.eval_world_seed(s2, i2)
    if (s1, i1) != (s2, i2):
        assert C.world_seed(s1, i1) != C.world_seed(s2, i2)


@pytest.mark.parametrize("args", [(1000, 0, "train"), (0, 10**6, "train"), (-1, 0, "train"), (0, 0, "val")])
def test_world_seed_ranges(args):
    with pytest.raises(ConfigError):
        C.world_seed(*args)


def test_plan_tasks_interleaves_kinds():
    tasks = C.plan_tasks(["corridor", "hall"], 2, 3)
    assert [(t.kind, t.seed, t.episode) for t in tasks] == [
        ("corridor", 3_000_000, 0),
        ("hall", 3_000_000, 1),
        ("corridor", 3_000_001, 2),
        ("hall", 3_000_001, 3),
    ]
    assert len({t.file for t in tasks}) == 4
    with pytest.raises(ConfigError, match="unknown world kind"):
        C.plan_tasks(["nowhere"], 1, 0)


TINY = {
    "max_steps": 12,
    "n_waypoints": 2,
    "min_leg": 1.5,
    "max_leg": 4.0,
    "world_params": {"corridor": {"layout": "straight"}},
}


def test_collect_resume_after_damage(tmp_path):
    out = tmp_path / "ds"
    rep = C.collect(out, ["corridor"], 2, 0, expert=TINY, use_ray=False, progress=False)
    assert len(rep.written) == 2 and rep.samples_written == 24
    man = Manifest.load(out)
    assert man.counts["samples"] == 24 and man.config["expert"]["max_steps"] == 12
    sha = {s.file: s.sha256 for s in man.shards}
    # a rerun skips everything (verified by sha256)
    rep2 = C.collect(out, ["corridor"], 2, 0, expert=TINY, use_ray=False, progress=False)
    assert rep2.written == [] and len(rep2.skipped) == 2
    # simulate a kill: one shard half-written over, the other written but not yet in the manifest, a temp file
    f0, f1 = sorted(sha)
    b = (out / f0).read_bytes()
    (out / f0).write_bytes(b[: len(b) // 3])
    man.shards = [s for s in man.shards if s.file != f1]
    man.save(out)
    (out / f".{f1}.abc.tmp").write_bytes(b"partial")
    assert len(open_dataset(out).skipped) == 2
    rep3 = C.collect(out, ["corridor"], 2, 0, expert=TINY, use_ray=False, progress=False)
    assert sorted(rep3.written) == [f0, f1] and sorted(rep3.redone) == [f0, f1]
    assert not list(out.glob(".*.tmp"))
    ds = open_dataset(out)
    assert ds.skipped == [] and len(ds) == 24
    assert {s.file: s.sha256 for s in ds.shards} == sha  # deterministic: the redone shards are identical
    with pytest.raises(ConfigError, match="max_steps"):
        C.collect(out, ["corridor"], 2, 0, expert={**TINY, "max_steps": 13}, use_ray=False, progress=False)


def test_cli_collect_and_info(tmp_path):
    out = tmp_path / "c"
    env = {**os.environ, "NUMBA_NUM_THREADS": "1"}
    base = [sys.executable, "-m", "lidarnav.cli", "dataset"]
    sets = ["--set", "max_steps=8", "--set", "n_waypoints=2", "--set", "min_leg=1.5", "--set", "max_leg=4.0"]
    r = subprocess.run(
        base + ["collect", "--kinds", "corridor", "--worlds", "1", "--out", str(out), "--no-ray", "--json", *sets],
        capture_output=True,
        text=True,
        env=env,
        timeout=240,
    )
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout.strip().splitlines()[-1])
    assert d["written"] == 1 and d["samples_written"] == 8
    r = subprocess.run(base + ["info", str(out), "--json"], capture_output=True, text=True, env=env, timeout=120)
    info = json.loads(r.stdout.strip().splitlines()[-1])
    assert info["samples"] == 8 and info["per_kind"] == {"corridor": 8} and sum(info["behaviour"].values()) == 8
    r = subprocess.run(base + ["info", str(tmp_path / "nothing")], capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 2 and "no manifest" in r.stderr


@pytest.mark.slow
@pytest.mark.skipif(
    os.environ.get("LIDARNAV_TEST_RAY") != "1",
    reason="Ray start-up takes 10-30 s here: set LIDARNAV_TEST_RAY=1 to run the one Ray collection test",
)
def test_collect_on_ray_equals_in_process(tmp_path):
    a = C.collect(tmp_path / "a", ["corridor"], 2, 0, expert=TINY, use_ray=False, progress=False)
    b = C.collect(tmp_path / "b", ["corridor"], 2, 0, expert=TINY, workers=2, use_ray=True, progress=False)
    assert len(a.written) == len(b.written) == 2
    sa = {s.file: s.sha256 for s in Manifest.load(tmp_path / "a").shards}
    sb = {s.file: s.sha256 for s in Manifest.load(tmp_path / "b").shards}
    assert sa == sb


def test_collect_records_world_without_room(tmp_path):
    bad = {**TINY, "min_leg": 200.0, "max_leg": 300.0}
    rep = C.collect(tmp_path, ["corridor"], 1, 0, expert=bad, use_ray=False, progress=False)
    assert rep.written == [] and len(rep.failed) == 1
    man = Manifest.load(tmp_path)
    assert "could not place" in man.worlds[0]["error"] and man.shards == []
    rep2 = C.collect(tmp_path, ["corridor"], 1, 0, expert=bad, use_ray=False, progress=False)
    assert rep2.written == [] and rep2.failed == rep.failed  # not retried


def test_collect_killed_then_resumed(tmp_path):
    """A real SIGKILL after the first shard: the rerun keeps that shard (sha256 verified) and does the rest."""
    import signal
    import time

    out = tmp_path / "k"
    code = (
        "import sys; from lidarnav.learning.collect import collect; "
        f"collect(sys.argv[1], ['corridor'], 3, 0, expert={TINY!r}, use_ray=False, progress=False)"
    )
    env = {**os.environ, "NUMBA_NUM_THREADS": "1"}
    proc = subprocess.Popen([sys.executable, "-c", code, str(out)], env=env)
    try:
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline and proc.poll() is None:
            if (out / "manifest.json").exists() and Manifest.load(out).shards:
                break
            time.sleep(0.05)
        killed = proc.poll() is None
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
    if not killed:
        pytest.skip("the collection finished before it could be killed (machine too fast for this test)")
    first = {s.file: s.sha256 for s in Manifest.load(out).shards}
    assert 1 <= len(first) < 3
    rep = C.collect(out, ["corridor"], 3, 0, expert=TINY, use_ray=False, progress=False)
    assert set(rep.skipped) == set(first) and len(rep.written) == 3 - len(first)
    ds = open_dataset(out)
    assert len(ds.shards) == 3 and ds.skipped == [] and len(ds) == 36
    assert all(s.sha256 == first[s.file] for s in ds.shards if s.file in first)
