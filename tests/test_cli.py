"""The command-line interfaces that acceptance checks call."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from typer.testing import CliRunner

from lidarnav.cli import app
from lidarnav.world import load_scene

runner = CliRunner()


def _ok(args):
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    return res.output


@pytest.mark.parametrize("kind", ["corridor", "office", "hall", "warehouse", "cluttered", "maze"])
def test_generate_same_seed_same_bytes(tmp_path, kind):
    a, b, c = tmp_path / "a.yaml", tmp_path / "b.yaml", tmp_path / "c.yaml"
    _ok(["world", "generate", "--kind", kind, "--seed", "3", "-o", str(a)])
    _ok(["world", "generate", "--kind", kind, "--seed", "3", "-o", str(b)])
    _ok(["world", "generate", "--kind", kind, "--seed", "4", "-o", str(c)])
    assert a.read_bytes() == b.read_bytes()
    assert a.read_bytes() != c.read_bytes()
    scene = load_scene(a)
    assert scene.name == kind and len(scene) > 0


def test_generate_is_byte_identical_across_processes(tmp_path):
    outs = []
    for i in range(2):
        p = tmp_path / f"w{i}.yaml"
        subprocess.run(
            [
                sys.executable,
                "-m",
                "lidarnav.cli",
                "world",
                "generate",
                "--kind",
                "office",
                "--seed",
                "7",
                "-o",
                str(p),
            ],
            check=True,
            capture_output=True,
            env={"PYTHONHASHSEED": str(i), "PATH": ""},
        )
        outs.append(p.read_bytes())
    assert outs[0] == outs[1]


def test_generate_unknown_kind_fails_clearly(tmp_path):
    res = runner.invoke(app, ["world", "generate", "--kind", "castle", "--seed", "1", "-o", str(tmp_path / "x.yaml")])
    assert res.exit_code == 2
    assert "castle" in res.output and not (tmp_path / "x.yaml").exists()


def test_show_writes_png(tmp_path):
    w = tmp_path / "w.yaml"
    _ok(["world", "generate", "--kind", "warehouse", "--seed", "1", "-o", str(w)])
    png = tmp_path / "w.png"
    _ok(["world", "show", str(w), "-o", str(png)])
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000


def test_import_barn_movingai_and_ros(tmp_path, data_dir):
    barn = data_dir / "barn" / "worlds" / "world_1.world.gz"
    mai = data_dir / "movingai" / "rooms" / "8room_000.map"
    if not barn.exists() or not mai.exists():
        pytest.skip(f"BARN / MovingAI files not found under {data_dir}")
    _ok(["world", "import", str(barn), "-o", str(tmp_path / "barn.yaml")])
    s = load_scene(tmp_path / "barn.yaml")
    assert all(x.kind == "circle" for x in s.solids) and s.goal is not None
    _ok(["world", "import", str(mai), "-o", str(tmp_path / "mai.yaml")])
    assert len(load_scene(tmp_path / "mai.yaml")) > 0
    # export to a ROS map and import it back
    ros = tmp_path / "office_map.yaml"
    _ok(["world", "export", "office", "--seed", "2", "-o", str(ros)])
    _ok(["world", "import", str(ros), "-o", str(tmp_path / "back.yaml")])
    assert len(load_scene(tmp_path / "back.yaml")) > 0


def test_import_malformed_file_names_file_and_field(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("image: missing.pgm\norigin: [0, 0, 0]\n")
    res = runner.invoke(app, ["world", "import", str(bad), "-o", str(tmp_path / "o.yaml")])
    assert res.exit_code == 2
    assert "bad.yaml" in res.output and "resolution" in res.output


def test_sim_demo_route_reaches_goal(tmp_path):
    out = _ok(
        [
            "sim",
            "--world",
            "cluttered",
            "--seed",
            "5",
            "-o",
            str(tmp_path / "run.png"),
            "--gif",
            str(tmp_path / "run.gif"),
            "--json",
            str(tmp_path / "run.json"),
        ]
    )
    rec = json.loads(out.strip().splitlines()[-1])
    assert rec["reached_goal"] and not rec["collided"]
    assert (tmp_path / "run.gif").read_bytes()[:3] == b"GIF"
    assert json.loads((tmp_path / "run.json").read_text()) == rec


def test_bench_sim_json_last_line():
    out = _ok(["bench", "sim", "--json", "--scale", "0.02", "--no-irsim", "--no-scaling"])
    rec = json.loads(out.strip().splitlines()[-1])
    for key in (
        "single_env_steps_per_s",
        "vec_env_steps_per_s",
        "irsim_steps_per_s",
        "vlp16_scan_ms",
        "camera_frame_ms",
    ):
        assert key in rec
    assert rec["irsim_steps_per_s"] is None
    assert rec["single_env_steps_per_s"] > 0 and rec["vec_env_steps_per_s"] > 0
    assert 0 < rec["vlp16_scan_ms"] < 1000 and 0 < rec["camera_frame_ms"] < 1000


@pytest.mark.parametrize(
    "cmd",
    [
        ["bench", "sim"],
        ["bench", "perception"],
        ["perceive"],
        ["navigate"],
        ["plan", "movingai"],
        ["eval", "barn"],
        ["eval", "il"],
        ["eval", "faults"],
        ["eval", "compare"],
        ["bench", "suite"],
        ["bench", "optimizers"],
        ["record"],
        ["export"],
        ["map", "build"],
        ["patrol"],
        ["eval", "obstacles"],
        ["slam", "eval"],
        ["slam", "run"],
        ["slam", "g2o"],
        ["world", "from-cloud"],
        ["dataset", "collect"],
        ["train", "il"],
        ["demo"],
    ],
)
def test_every_interface_command_is_registered(cmd):
    """The commands the issues' acceptance checks call exist (a rewrite of cli.py once dropped one)."""
    res = CliRunner().invoke(app, [*cmd, "--help"])
    assert res.exit_code == 0, res.output
    assert "Usage" in res.output
