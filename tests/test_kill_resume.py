"""Faults of the process (issue 23): the real CLI killed with SIGKILL in the middle of dataset collection, training
and an evaluation; the rerun resumes and ends with what an uninterrupted run gives (same dataset arrays, same final
weights and optimiser state, same episode records but for wall-clock fields). Half-written files (a truncated
shard, manifest, checkpoint or record line) are never read as valid: they are redone or refused with the project's
error."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from lidarnav.errors import CheckpointError, ConfigError
from lidarnav.eval.records import RecordStore, partial_path, read_records
from lidarnav.learning import collect as C
from lidarnav.learning.dataset import Manifest, open_dataset

ENV = {**os.environ, "NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
CLI = [sys.executable, "-m", "lidarnav.cli"]
WALL = {"wall_s", "train_seconds", "samples_per_s", "control_ms_mean"}  # wall-clock: may differ on a resumed run

torch.set_num_threads(1)


def _run(args, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    r = subprocess.run(CLI + args, cwd=cwd, env=ENV, capture_output=True, text=True, timeout=timeout)
    assert r.returncode == 0, r.stderr[-3000:]
    return r


def _descendants(pid: int) -> list[int]:
    """The live processes below ``pid`` (from /proc)."""
    kids: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if fields[0] != "Z":
            kids.setdefault(int(fields[1]), []).append(int(d.name))
    out, todo = [], [pid]
    while todo:
        for c in kids.get(todo.pop(), []):
            out.append(c)
            todo.append(c)
    return out


def _alive(pid: int) -> bool:
    try:
        return (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _kill_when(args, cwd: Path, ready, timeout: float = 240) -> None:
    """Start the CLI, SIGKILL it as soon as ``ready()`` holds (skip the test when it finished first); every
    process it started must end on its own within a few seconds (no orphaned pool workers)."""
    log = open(cwd / "killed.log", "w")
    proc = subprocess.Popen(CLI + args, cwd=cwd, env=ENV, stdout=log, stderr=subprocess.STDOUT)
    kids: list[int] = []
    try:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and proc.poll() is None:
            try:
                if ready():
                    break
            except (OSError, ValueError, CheckpointError):  # a file between creation and content: poll on
                pass
            time.sleep(0.01)
        running = proc.poll() is None
        kids = _descendants(proc.pid)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
        log.close()
    if not running:
        pytest.skip(f"{args[:2]} finished (rc {proc.returncode}) before it could be killed: machine too fast")
    assert proc.returncode == -signal.SIGKILL
    deadline = time.monotonic() + 15
    while time.monotonic() < deadline and any(_alive(k) for k in kids):
        time.sleep(0.1)
    left = [k for k in kids if _alive(k)]
    for k in left:  # clean up before failing
        os.kill(k, signal.SIGKILL)
    assert not left, f"processes of the killed run still alive: {left}"


def _strip(obj):
    """``obj`` without its wall-clock fields (at any depth)."""
    if isinstance(obj, dict):
        return {k: _strip(v) for k, v in obj.items() if k not in WALL}
    if isinstance(obj, list):
        return [_strip(v) for v in obj]
    return obj


# ---------------------------------------------------------------------------------------------------------
# dataset collection
# ---------------------------------------------------------------------------------------------------------
TOUR = {"max_steps": 24, "n_waypoints": 2, "min_leg": 1.5, "max_leg": 4.0}
WORLDS = 4


def _collect_args(out: Path) -> list[str]:
    sets = [a for k, v in TOUR.items() for a in ("--set", f"{k}={v}")]
    sets += ["--set", "world_params={corridor: {layout: straight}}"]
    return ["dataset", "collect", "--kinds", "corridor", "--worlds", str(WORLDS), "--out", str(out), "--no-ray",
            "--json", *sets]


def _dataset(path: Path) -> dict[str, np.ndarray]:
    ds = open_dataset(path)
    assert ds.skipped == []
    return ds.arrays()


@pytest.fixture(scope="module")
def reference_dataset(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ref") / "ds"
    expert = {**TOUR, "world_params": {"corridor": {"layout": "straight"}}}
    rep = C.collect(out, ["corridor"], WORLDS, 0, expert=expert, use_ray=False, progress=False)
    assert len(rep.written) == WORLDS
    return out


@pytest.mark.slow
def test_collection_killed_mid_shard_resumes_to_the_same_dataset(tmp_path, reference_dataset):
    out = tmp_path / "ds"

    def one_shard() -> bool:
        return len(Manifest.load(out).shards) >= 1

    _kill_when(_collect_args(out), tmp_path, one_shard)
    before = {s.file: s.sha256 for s in Manifest.load(out).shards}
    assert 1 <= len(before) < WORLDS
    d = json.loads(_run(_collect_args(out), tmp_path).stdout.strip().splitlines()[-1])
    assert d["skipped_complete"] == len(before) and d["written"] == WORLDS - len(before)
    assert not list(out.glob(".*.tmp"))
    ref = {s.file: s.sha256 for s in Manifest.load(reference_dataset).shards}
    assert {s.file: s.sha256 for s in Manifest.load(out).shards} == ref  # byte-identical shards
    a, b = _dataset(out), _dataset(reference_dataset)
    assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)


def test_half_written_shard_and_manifest_are_redone(tmp_path, reference_dataset):
    import shutil

    out = tmp_path / "ds"
    shutil.copytree(reference_dataset, out)
    expert = {**TOUR, "world_params": {"corridor": {"layout": "straight"}}}
    ref = {s.file: s.sha256 for s in Manifest.load(reference_dataset).shards}
    f0 = sorted(ref)[1]
    b = (out / f0).read_bytes()
    (out / f0).write_bytes(b[: len(b) // 2])  # a shard cut short
    ds = open_dataset(out)
    assert [f for f, _ in ds.skipped] == [f0] and "sha256" in ds.skipped[0][1]
    with pytest.raises(CheckpointError, match="truncated"):
        from lidarnav.learning.dataset import read_shard

        read_shard(out / f0)
    rep = C.collect(out, ["corridor"], WORLDS, 0, expert=expert, use_ray=False, progress=False)
    assert rep.redone == [f0] and rep.written == [f0]
    # a manifest cut short: set aside, every shard verified again by content and rewritten identically
    m = (out / "manifest.json").read_bytes()
    (out / "manifest.json").write_bytes(m[: len(m) // 2])
    with pytest.raises(CheckpointError, match="unreadable manifest"):
        open_dataset(out)
    rep = C.collect(out, ["corridor"], WORLDS, 0, expert=expert, use_ray=False, progress=False)
    assert len(rep.written) == WORLDS and list(out.glob("manifest.json.broken-*"))
    assert {s.file: s.sha256 for s in Manifest.load(out).shards} == ref
    a, b = _dataset(out), _dataset(reference_dataset)
    assert all(np.array_equal(a[k], b[k]) for k in a)


# ---------------------------------------------------------------------------------------------------------
# training
# ---------------------------------------------------------------------------------------------------------
def _train_cfg(run: Path) -> dict:
    return {
        "dataset": "synthetic",
        "synthetic": {"episodes": 12, "steps": 32, "seed": 3},
        "model": {"kind": "navcnn", "size": "compact", "overrides": {"channels": 8, "fc": [32, 32, 16]}},
        "epochs": 5,
        "batch_size": 32,
        "lr": 2e-3,
        "patience": 0,
        "mirror": True,  # draws from its own per-epoch generator: a resumed run must draw the same
        "checkpoint_dir": str(run),
        "threads": 1,
        "progress": False,
        "torchscript": False,
    }


def _same_state(a, b, where: str = "state") -> None:
    """``a`` and ``b`` (state dicts, nested dicts / lists of tensors and numbers) are bit-identical."""
    if isinstance(a, torch.Tensor):
        assert isinstance(b, torch.Tensor) and a.dtype == b.dtype and torch.equal(a, b), where
    elif isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), where
        for k in a:
            _same_state(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list | tuple):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _same_state(x, y, f"{where}[{i}]")
    else:
        assert a == b, where


@pytest.mark.slow
def test_training_killed_mid_run_resumes_to_the_same_weights(tmp_path):
    import yaml

    from lidarnav.learning.train_il import load_checkpoint, train

    ref = tmp_path / "ref"
    train(_train_cfg(ref), log=lambda *a, **k: None)
    run = tmp_path / "run"
    cfg_file = tmp_path / "train.yaml"
    cfg_file.write_text(yaml.safe_dump(_train_cfg(run)))
    args = ["train", "il", "--config", str(cfg_file)]
    _kill_when(args, tmp_path, lambda: (run / "last.pt").is_file())
    done = load_checkpoint(run / "last.pt")["epochs_done"]
    assert 1 <= done < 5, done
    r = _run(args + ["--resume"], tmp_path)
    assert f"resumed {run / 'last.pt'} after epoch" in r.stdout + r.stderr
    assert not list(run.glob(".*.tmp"))
    a, b = load_checkpoint(run / "last.pt"), load_checkpoint(ref / "last.pt")
    _same_state(a["model_state"], b["model_state"])  # bit-identical weights
    _same_state(a["optim_state"], b["optim_state"])  # and Adam moments, step counts
    ta = {k: v for k, v in a.items() if k not in ("model_state", "optim_state", "train_config")}
    tb = {k: v for k, v in b.items() if k not in ("model_state", "optim_state", "train_config")}
    assert _strip(ta) == _strip(tb)
    best_a = torch.load(run / "best.pt", weights_only=True)
    best_b = torch.load(ref / "best.pt", weights_only=True)
    _same_state(best_a, best_b)
    ha, hb = (json.loads((d / "history.json").read_text()) for d in (run, ref))
    assert _strip(ha) == _strip(hb) and len(ha) == 5
    sa = json.loads((run / "summary.json").read_text())
    sb = json.loads((ref / "summary.json").read_text())
    assert {k: v for k, v in sa.items() if k != "weights"} == {k: v for k, v in sb.items() if k != "weights"}


def test_kill_after_the_last_checkpoint_still_ends_complete(tmp_path):
    from lidarnav.learning.train_il import train

    run = tmp_path / "run"
    cfg = {**_train_cfg(run), "epochs": 2, "synthetic": {"episodes": 4, "steps": 8, "seed": 0}}
    train(cfg, log=lambda *a, **k: None)
    full = json.loads((run / "history.json").read_text())
    # killed after the last epoch's last.pt: history.json of the epoch before, no summary.json
    (run / "history.json").write_text(json.dumps(full[:1]))
    (run / "summary.json").unlink()
    s = train(cfg, resume=True, log=lambda *a, **k: None)
    assert s["epochs_done"] == 2 and json.loads((run / "history.json").read_text()) == full
    assert (run / "summary.json").is_file()


def test_half_written_checkpoint_is_refused(tmp_path):
    from lidarnav.learning.train_il import load_weights, train

    run = tmp_path / "run"
    cfg = {**_train_cfg(run), "epochs": 1, "synthetic": {"episodes": 4, "steps": 8, "seed": 0}}
    train(cfg, log=lambda *a, **k: None)
    for name in ("last.pt", "best.pt"):
        b = (run / name).read_bytes()
        (run / name).write_bytes(b[: len(b) * 2 // 3])
    with pytest.raises(CheckpointError, match="last.pt: not a readable torch file"):
        train({**cfg, "epochs": 2}, resume=True, log=lambda *a, **k: None)
    with pytest.raises(CheckpointError, match="best.pt: not a readable torch file"):
        load_weights(run / "best.pt")
    # the temporary file of a write killed before its rename is cleaned away and never read
    (run / ".last.pt.x1y2.tmp").write_bytes(b"partial")
    (run / "last.pt").unlink()
    train({**cfg, "epochs": 1}, resume=True, log=lambda *a, **k: None)
    assert not list(run.glob(".*.tmp"))


# ---------------------------------------------------------------------------------------------------------
# evaluation
# ---------------------------------------------------------------------------------------------------------
EVAL_SET = {"time_base": 3.0, "time_per_m": 0.0, "min_leg": 1.0, "max_leg": 4.0}
EPISODES = 4


def _eval_args(out: Path) -> list[str]:
    sets = [a for k, v in EVAL_SET.items() for a in ("--set", f"{k}={v}")]
    return ["eval", "il", "--model", "il-cnn-compact", "--kinds", "corridor,office", "--episodes", str(EPISODES),
            "--seed", "0", "--localization", "odometry", "--json", "--out", str(out), *sets]


@pytest.fixture(scope="module")
def reference_eval(tmp_path_factory) -> dict:
    from lidarnav.eval.il_eval import run_cli

    out = tmp_path_factory.mktemp("eval") / "ref.json"
    run_cli("il-cnn-compact", "corridor,office", EPISODES, 0, localization="odometry", out=out, overrides=EVAL_SET)
    assert not partial_path(out).exists()
    return json.loads(out.read_text())


@pytest.mark.slow
def test_evaluation_killed_mid_run_resumes_to_the_same_records(tmp_path, reference_eval):
    out = tmp_path / "run.json"
    side = partial_path(out)

    def one_record() -> bool:
        return len(read_records(side)[1]) >= 1

    _kill_when(_eval_args(out) + ["--workers", "2"], tmp_path, one_record)  # workers do not change the records
    assert not out.exists()
    header, recs, _ = read_records(side)
    assert header["evaluation"] == "il" and 1 <= len(recs) < EPISODES
    _run(_eval_args(out), tmp_path)
    assert not side.exists()
    got = json.loads(out.read_text())
    assert [r["episode"] for r in got["records"]] == list(range(EPISODES))
    by_episode = {r["episode"]: r for r in got["records"]}
    assert all(by_episode[r["episode"]] == r for r in recs)  # the killed run's records are kept as they were
    assert _strip(got) == _strip(reference_eval)


def test_torn_record_line_is_redone_and_a_damaged_one_refused(tmp_path, reference_eval):
    from lidarnav.eval.il_eval import ILEvalConfig, evaluate, make_episodes

    cfg = ILEvalConfig(localization="odometry", **EVAL_SET)
    eps = make_episodes(["corridor", "office"], 3, 0, cfg)
    side = tmp_path / "e.partial.jsonl"
    first = evaluate(eps[:2], "il-cnn", "il-cnn-compact", cfg, record_file=side)
    lines = side.read_bytes().split(b"\n")
    assert len(lines) == 4 and lines[-1] == b""  # header, two records, nothing after the last newline
    side.write_bytes(b"\n".join(lines[:2]) + b"\n" + lines[2][: len(lines[2]) // 2])  # killed mid-line
    header, recs, good = read_records(side)
    assert len(recs) == 1 and good == len(lines[0]) + len(lines[1]) + 2
    seen = []
    again = evaluate(eps[:2], "il-cnn", "il-cnn-compact", cfg, record_file=side,
                     progress=lambda r, d, n: seen.append(r["episode"]))
    assert seen == [1] and _strip(again) == _strip(first) and again[0] == first[0]
    assert side.read_bytes().count(b"\n") == 3  # the torn line was cut off, not left before the new one
    # a bad line that is not the last is damage, not a kill: refused
    raw = side.read_bytes().split(b"\n")
    side.write_bytes(b"\n".join([raw[0], raw[1][:20], raw[2], b""]))
    with pytest.raises(CheckpointError, match="line 2"):
        evaluate(eps[:2], "il-cnn", "il-cnn-compact", cfg, record_file=side)
    # other arguments: refused, naming what differs
    side.unlink()
    evaluate(eps[:1], "il-cnn", "il-cnn-compact", cfg, record_file=side)
    with pytest.raises(CheckpointError, match="config.localization"):
        evaluate(eps[:1], "il-cnn", "il-cnn-compact", ILEvalConfig(**EVAL_SET), record_file=side)
    with pytest.raises(CheckpointError, match="episodes"):
        evaluate(eps[:2], "il-cnn", "il-cnn-compact", cfg, record_file=side)
    with pytest.raises(CheckpointError, match="weights_sha256"):  # other weights
        evaluate(eps[:1], "il-cnn", "il-cnn-scan", cfg, record_file=side)


def test_record_store_basics(tmp_path):
    p = tmp_path / "r.partial.jsonl"
    with RecordStore(p, {"a": (1, 2)}, ("world", "trial")) as s:
        assert len(s) == 0
        s.append({"world": 3, "trial": 0, "x": np.float64(0.5), "n": np.int64(2)})
        with pytest.raises(ConfigError, match="another evaluation is writing"):
            RecordStore(p, {"a": (1, 2)}, ("world", "trial"))
    s = RecordStore(p, {"a": [1, 2]}, ("world", "trial"))  # the header as JSON reads it: tuple == list
    assert (3, 0) in s and s.resumed == 1 and s.records() == [{"world": 3, "trial": 0, "x": 0.5, "n": 2}]
    s.discard()
    assert not p.exists() and not list(tmp_path.iterdir())
    p.write_text('{"not": "a header"}\n')
    with pytest.raises(CheckpointError, match="header"):
        RecordStore(p, {}, "episode")
    p.write_bytes(b'{"format": "lidarnav-rec')  # a header torn before its rename could not exist; still: redone
    RecordStore(p, {"b": 1}, "episode").close()
    assert read_records(p)[0] == {"b": 1}


def test_barn_resumes_from_its_record_file(tmp_path):
    from lidarnav.data import data_path
    from lidarnav.eval.barn import find_barn_worlds, run_barn

    barn = data_path("barn")
    if not (barn / "worlds").is_dir():
        pytest.skip(f"no BARN worlds at {barn}")
    chosen = [n for n, _, _ in find_barn_worlds(barn)][:2]
    kw = {"worlds": chosen, "trials": 1, "time_limit": 15.0}
    ref = run_barn(barn, out=tmp_path / "ref.json", **kw)
    out = tmp_path / "run.json"

    class Killed(Exception):
        pass

    def die(rec, done, total):
        raise Killed  # the process dies after the first trial is recorded

    with pytest.raises(Killed):
        run_barn(barn, out=out, progress=die, **kw)
    assert not out.exists() and len(read_records(partial_path(out))[1]) == 1
    seen = []
    res = run_barn(barn, out=out, progress=lambda r, d, n: seen.append((r["world"], d)), **kw)
    assert seen == [(chosen[1], 2)] and not partial_path(out).exists()
    assert _strip(res["records"]) == _strip(ref["records"])
    assert _strip(json.loads(out.read_text())) == _strip(json.loads((tmp_path / "ref.json").read_text()))
    with pytest.raises(Killed):  # a sidecar of this run ...
        run_barn(barn, out=out, progress=die, **kw)
    with pytest.raises(CheckpointError, match="trials"):  # ... is refused by a run of other arguments
        run_barn(barn, out=out, **{**kw, "trials": 2})
