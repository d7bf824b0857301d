"""``lidarnav eval il --worlds``: episodes in given world files (scene YAML, ROS map, BARN world)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from lidarnav.data import data_root
from lidarnav.errors import ConfigError
from lidarnav.eval.il_eval import ILEvalConfig, make_world_episodes, run_episode, world_files
from lidarnav.robot import preset
from lidarnav.world.generators import generate
from lidarnav.world.importers import import_world, save_ros_map
from lidarnav.world.io import save_scene


@pytest.fixture(scope="module")
def world_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("worlds")
    save_scene(generate("office", 4242), d / "office.yaml")
    save_ros_map(generate("corridor", 4343), d / "corridor_map.yaml")
    (d / "notes.txt").write_text("not a world")
    return d


def test_world_files_expand_folders_and_lists(world_dir):
    files = world_files([str(world_dir)])
    assert [f.rsplit("/", 1)[1] for f in files] == ["corridor_map.yaml", "office.yaml"]
    assert world_files([f"{world_dir}/office.yaml,{world_dir}/corridor_map.yaml"]) == files[::-1]
    with pytest.raises(ConfigError, match="does not exist"):
        world_files([str(world_dir / "nope.yaml")])
    with pytest.raises(ConfigError, match="at least one"):
        world_files([])


def test_world_episodes_free_seeded_within_bounds(world_dir):
    cfg = ILEvalConfig()
    eps = make_world_episodes([str(world_dir)], 6, 3, cfg)
    again = make_world_episodes([str(world_dir)], 6, 3, cfg)
    assert eps == again
    assert eps != make_world_episodes([str(world_dir)], 6, 4, cfg)
    assert [e.kind for e in eps] == ["corridor_map.yaml", "office.yaml"] * 3
    robot = preset(cfg.robot)
    for e in eps:
        sc = import_world(e.world_file)
        assert e.scene().bounds == sc.bounds
        assert cfg.min_leg <= e.distance <= cfg.max_leg
        from lidarnav.sim.simulator import Simulator

        sim = Simulator(sc, robot, {})
        assert sim.collides(*e.start) < 0 and sim.collides(e.goal[0], e.goal[1], 0.0) < 0
        assert e.world_seed >= 10**9


def test_classic_navigator_runs_a_given_world(world_dir):
    ep = make_world_episodes([str(world_dir / "office.yaml")], 1, 0, ILEvalConfig(max_leg=5.0))[0]
    rec = run_episode(ep, None, ILEvalConfig(max_leg=5.0))
    assert rec["kind"] == "office.yaml" and rec["outcome"] in ("success", "stopped", "timeout", "collision")
    assert math.isfinite(rec["goal_error_m"])


def test_cli_worlds_json(world_dir):
    from lidarnav.cli import app

    r = CliRunner().invoke(app, ["eval", "il", "--controller", "classic", "--worlds", str(world_dir / "office.yaml"),
                                 str(world_dir / "corridor_map.yaml"), "--episodes", "2", "--seed", "5",
                                 "--set", "max_leg=5.0", "--json"])
    assert r.exit_code == 0, r.output
    s = json.loads(r.output.strip().splitlines()[-1])
    for k in ("episodes", "success", "collision", "timeout", "mean_goal_error_m"):
        assert k in s
    assert s["episodes"] == 2 and set(s["per_kind"]) == {"office.yaml", "corridor_map.yaml"}
    bad = CliRunner().invoke(app, ["eval", "il", "--controller", "classic", "--worlds", str(world_dir / "x.yaml")])
    assert bad.exit_code != 0 and "does not exist" in bad.output


def test_barn_world_episodes_when_data_present():
    root = data_root() / "barn" / "worlds"
    if not root.is_dir():
        pytest.skip(f"BARN worlds not found under {root} (set LIDARNAV_DATA)")
    eps = make_world_episodes([str(root / "world_1.world.gz")], 2, 1, ILEvalConfig())
    assert all(np.isfinite(e.start).all() for e in eps)
