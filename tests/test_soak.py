"""Soak (issue 23) at a small size: environment episodes and navigator missions in one process leave the open file
descriptors and threads as they were after the warm-up and the resident memory nearly so; the full size runs on
demand (``python benchmarks/soak.py --env-episodes 10000 --missions 1000``, docs/BENCHMARKS.md)."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from lidarnav.errors import ConfigError
from lidarnav.eval import soak
from lidarnav.eval.soak import SoakConfig, process_usage, run_soak, soak_table


def test_process_usage_reads_proc():
    u = process_usage()
    assert u["rss_mb"] > 10 and u["peak_rss_mb"] >= u["rss_mb"]
    fd = os.open(os.devnull, os.O_RDONLY)
    try:
        assert process_usage()["fds"] == u["fds"] + 1
    finally:
        os.close(fd)
    assert u["threads"] >= u["py_threads"] >= 1


@pytest.mark.slow
def test_small_soak_leaks_nothing():
    # 200 environment episodes (100 Nav-v0, 100 NavVecEnv) and 10 navigator missions; a small run's RSS is noisy
    # (allocator arenas, numba's caches settling), so it may grow by 10 % or 20 MB, descriptors and threads not
    cfg = SoakConfig(env_episodes=200, missions=10, rounds=4, max_rss_growth=0.10, max_rss_growth_mb=20.0)
    res = run_soak(cfg)
    v = res.verdict
    assert v["env_episodes"] >= 200 and v["env_episodes_single"] == 100 and v["missions"] == 10
    assert v["env_episodes_vector"] >= 100 and v["env_steps"] > 200
    assert v["mission_success"] >= 0.8  # the missions are real ones: the navigator gets there
    assert v["ok_fds"] and v["fds_end"] <= v["fds_warm"], res.rows  # (<=: an earlier test's garbage may close some)
    assert v["ok_threads"] and v["threads_end"] <= v["threads_warm"], res.rows
    assert v["ok_rss"], res.rows
    assert v["ok"]
    table = soak_table(res)
    assert "after warm-up" in table and table.count("\n") == len(res.rows) + 2


def test_a_leak_is_reported(monkeypatch, capsys):
    kept: list = []

    def leaky(first, n, cfg):  # a fake mission that keeps a descriptor, 100 MB and a thread alive
        import threading

        kept.append(open(os.devnull))
        kept.append(np.ones(12_500_000))
        ev = threading.Event()
        kept.append(ev)
        threading.Thread(target=ev.wait, daemon=True).start()
        return {"missions": n, "success": n, "sim_s": 0.0}

    monkeypatch.setattr(soak, "_missions", leaky)
    try:
        # a tight allowance: in a long pytest worker the warm-up RSS may be gigabytes, and 5 % of it would hide 200 MB
        rc = soak.main(["--env-episodes", "3", "--missions", "3", "--rounds", "3", "--max-rss-growth", "0.001",
                        "--json"])
        d = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    finally:
        for k in kept:
            if hasattr(k, "close"):
                k.close()
            elif hasattr(k, "set"):
                k.set()
    assert rc == 1 and not d["ok"]
    assert not d["ok_fds"] and d["fds_end"] >= d["fds_warm"] + 1
    assert not d["ok_threads"] and d["threads_end"] >= d["threads_warm"] + 1
    assert not d["ok_rss"] and d["rss_growth_mb"] > 150, d


def test_bad_config():
    with pytest.raises(ConfigError, match="rounds"):
        SoakConfig(rounds=1)
    with pytest.raises(ConfigError, match="not both 0"):
        SoakConfig(env_episodes=0, missions=0)
