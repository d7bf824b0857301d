"""Paper 002 closed-loop pieces: the PWM actuator, the corridor_loop world, the expert, the fusion controller."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from lidarnav.errors import CheckpointError
from lidarnav.eval.fusion_eval import discretise
from lidarnav.planning.base import Observation, make_controller
from lidarnav.robot import Command
from lidarnav.sim.pwm import PwmActuator, omega_to_pwm, pwm_to_omega
from lidarnav.world.generators import generate
from lidarnav.world.generators.loops import loop_ring


def test_pwm_gain_curve_through_the_papers_points():
    for p, w in ((4, 0.15), (8, 0.56), (16, 1.89)):
        assert pwm_to_omega(p) == pytest.approx(-w)  # + % = right turn = clockwise
        assert pwm_to_omega(-p) == pytest.approx(w)
        assert omega_to_pwm(-w) == pytest.approx(p)
    ps = np.linspace(-60, 60, 241)
    assert np.allclose(omega_to_pwm(pwm_to_omega(ps)), ps)
    assert pwm_to_omega(100, omega_max=2.6) == pytest.approx(-2.6)
    assert np.all(np.diff(pwm_to_omega(ps)) <= 0)


def test_pwm_actuator_first_order_lag():
    a = PwmActuator(tau=0.25, dt=0.1)
    outs = [a.apply(0.0, Command(0.5, 1.0), 0.4).omega for _ in range(30)]
    assert outs[0] == pytest.approx(1 - 0.25 / 0.1 * (1 - math.exp(-0.4)))  # mean over the first step
    assert a.omega == pytest.approx(1 - math.exp(-30 * 0.1 / 0.25))
    assert all(b > c for b, c in zip(outs[1:], outs[:-1], strict=False)) and outs[-1] < 1.0
    a.reset()
    assert a.omega == 0.0


def test_loop_ring_and_world():
    m = np.ones((5, 6), bool)
    m[3:, 4:] = False  # a notch
    ring = loop_ring(m)
    assert ring is not None and len(ring) == 2 * 6 + 2 * 5 - 4
    assert all(abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1 for a, b in zip(ring, ring[1:] + ring[:1], strict=True))
    thin = np.ones((5, 6), bool)
    thin[2:, 2:5] = False  # leaves a one-tile-wide spur: not a simple ring
    assert loop_ring(thin) is None
    sc = generate("corridor_loop", 7, tiles=(6, 5), notches=1)
    loop = np.asarray(sc.meta["loop"])
    assert sc.meta["params"]["notches"] == 1 and loop.shape[1] == 2
    area = 0.5 * np.sum(loop[:, 0] * np.roll(loop[:, 1], -1) - np.roll(loop[:, 0], -1) * loop[:, 1])
    assert area > 0  # counter-clockwise
    from lidarnav.sim.simulator import Simulator

    sim = Simulator(sc, "p3dx", {}, 0.1, record=False)
    assert all(sim.collides(x, y, 0.0) < 0 for x, y in loop)  # the centre line is free
    from lidarnav.world.io import scene_to_text

    assert scene_to_text(generate("corridor_loop", 7, tiles=(6, 5), notches=1)) == scene_to_text(sc)


def _weights(tmp_path, arch="gated_dropout"):
    from lidarnav.learning.fusion.models import Normalizer, build_fusion, save_fusion

    torch.manual_seed(0)
    st = Normalizer((100.0, 100.0, 100.0), (50.0, 50.0, 50.0), (3.0,), (2.0,))
    return save_fusion(tmp_path / "m.pt", build_fusion(arch, size="compact").eval(), st)


def test_fusion_controller_inputs_and_fallback(tmp_path):
    import lidarnav.learning.fusion.controller  # noqa: F401

    p = _weights(tmp_path)
    ctl = make_controller("fusion-gated-dropout", model=str(p))
    cam = np.random.default_rng(0).integers(0, 255, (120, 160, 3), dtype=np.uint8)
    lid = np.random.default_rng(1).uniform(0, 8, (1, 900, 16)).astype(np.float32)
    cmd = ctl.act(Observation(0.0, (0, 0, 0), extra={"camera": cam, "lidar": lid}))
    assert cmd.v == 0.5 and "fallback" not in ctl.last_info
    assert cmd.omega == pytest.approx(pwm_to_omega(ctl.last_info["pwm"], ctl.omega_max))
    ctl.act(Observation(0.0, (0, 0, 0), extra={"camera": None, "lidar": lid}))
    assert ctl.last_info["fallback"].startswith("camera off (missing")
    ctl.act(Observation(0.0, (0, 0, 0), extra={"camera": cam, "lidar": np.zeros((16, 900))}))
    assert "lidar off (shape" in ctl.last_info["fallback"]
    nan = np.full((1, 900, 16), np.nan, np.float32)
    ctl.act(Observation(0.0, (0, 0, 0), extra={"camera": cam, "lidar": nan}))
    assert "non-finite" in ctl.last_info["fallback"]
    assert ctl.act(Observation(0.0, (0, 0, 0), extra={})) == Command(0.0, 0.0) and "stopped" in ctl.last_info
    with pytest.raises(CheckpointError, match="expected 'emb'"):
        make_controller("fusion-emb", model=str(p), arch="emb")
    with pytest.raises(CheckpointError, match="neither a fusion weights file"):
        make_controller("fusion-gated", model=str(tmp_path / "nope.pt"))


def test_discretise_band():
    assert list(discretise([-10.5, -10.0, 0.0, 10.0, 10.5])) == [-1, 0, 0, 0, 1]


def test_shipped_weights_and_cli_commands():
    from typer.testing import CliRunner

    import lidarnav.learning.fusion.controller as fc
    from lidarnav.cli import app

    ctl = make_controller("fusion-gated-dropout")
    assert ctl.net.config.arch == "gated_dropout" and ctl.weights.name == "fusion-gated-dropout.pt"
    if not (fc.WEIGHTS_DIR / "fusion-conemb.pt").is_file():
        with pytest.raises(CheckpointError, match="fusion-conemb.*not installed"):
            make_controller("fusion-conemb")
    runner = CliRunner()
    for cmd in (
        ["eval", "fusion"],
        ["eval", "fusion-laps"],
        ["eval", "fusion-saliency"],
        ["train", "fusion"],
        ["dataset", "fusion"],
    ):
        assert runner.invoke(app, [*cmd, "--help"]).exit_code == 0, cmd
