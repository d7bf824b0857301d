"""g2o reader/writer, χ² and GTSAM optimisation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from lidarnav.data import data_path
from lidarnav.errors import LogFileError
from lidarnav.geometry import Pose2, wrap_angle
from lidarnav.io.g2o import (
    G2OGraph2D,
    G2OGraph3D,
    chi2,
    info_from_upper,
    optimize_g2o,
    read_g2o,
    se2_between,
    se2_compose,
    se2_inverse,
    se2_log,
    upper_from_info,
    write_g2o,
)


def _real(name: str):
    p = data_path("posegraph_g2o", name)
    if not p.is_file():
        pytest.skip(f"g2o file {p} not found")
    return read_g2o(p)


finite = st.floats(-50, 50, allow_nan=False)
angle = st.floats(-math.pi, math.pi, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(st.tuples(finite, finite, angle), st.tuples(finite, finite, angle))
def test_se2_ops_match_pose2(a, b):
    pa, pb = Pose2(*a), Pose2(*b)
    np.testing.assert_allclose(se2_compose(np.array(a), np.array(b))[:2], pa.compose(pb).as_array()[:2], atol=1e-9)
    d = se2_between(np.array(a), np.array(b))
    ref = pa.between(pb).as_array()
    np.testing.assert_allclose(d[:2], ref[:2], atol=1e-8)
    assert abs(wrap_angle(d[2] - ref[2])) < 1e-9
    np.testing.assert_allclose(se2_compose(np.array(a), se2_inverse(np.array(a)))[:2], 0.0, atol=1e-8)


@settings(max_examples=60, deadline=None)
@given(st.tuples(finite, finite, st.floats(-3.1, 3.1)))
@example((1.0, 1.0, 1e-10))
@example((0.0, 0.0, 5e-324))
@example((50.0, -50.0, -5e-10))
@example((3.0, 4.0, 0.0))
def test_se2_log_matches_gtsam(p):
    import gtsam

    x, y, w = p
    got = se2_log(np.array(p))
    # GTSAM's closed form cancels for tiny w (hypothesis found p = (0, 32.5, 1.19e-7): ours w/2 * y = 1.937e-6
    # exactly, GTSAM 1.907e-6; and p = (1, 1, 1e-10): GTSAM 1 + 8e-8 where the log is 1 + 5e-11), so below
    # |w| = 1e-4 the reference is the series V(w)^-1 t = (1 - w^2/12) t + (w/2) (y, -x), exact to O(w^4 |t|)
    if abs(w) < 1e-4:
        c = 1.0 - w * w / 12.0
        ref = np.array([c * x + 0.5 * w * y, -0.5 * w * x + c * y, w])
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12 * (1.0 + abs(x) + abs(y)))
    else:
        tol = 1e-8 * (1.0 + abs(x) + abs(y))
        np.testing.assert_allclose(got, gtsam.Pose2.Logmap(gtsam.Pose2(*p)), rtol=0, atol=tol)


@pytest.mark.parametrize("n", [3, 6])
def test_info_upper_roundtrip(n):
    rng = np.random.default_rng(n)
    a = rng.normal(size=(n, n))
    m = a @ a.T + n * np.eye(n)
    np.testing.assert_allclose(info_from_upper(upper_from_info(m)), m)


def _synthetic(rng, n=30, loops=15, with_vertices=True) -> tuple[str, np.ndarray]:
    """A g2o text of a noisy odometry chain plus loop edges; returns (text, true poses)."""
    true = np.zeros((n, 3))
    for k in range(1, n):
        true[k] = se2_compose(true[k - 1], np.array([1.0, 0.0, 2 * math.pi / n]))
    lines = []
    guess = np.zeros((n, 3))
    info = "100 0 0 100 0 400"
    for k in range(1, n):
        z = se2_between(true[k - 1], true[k]) + rng.normal(0, [0.05, 0.05, 0.02])
        guess[k] = se2_compose(guess[k - 1], z)
        lines.append(f"EDGE_SE2 {k - 1} {k} {z[0]} {z[1]} {z[2]} {info}")
    for _ in range(loops):
        i, j = sorted(rng.choice(n, 2, replace=False))
        z = se2_between(true[i], true[j]) + rng.normal(0, [0.01, 0.01, 0.005])
        lines.append(f"EDGE_SE2 {i} {j} {z[0]} {z[1]} {z[2]} 10000 0 0 10000 0 40000")
    if with_vertices:
        lines = [f"VERTEX_SE2 {k} {p[0]} {p[1]} {p[2]}" for k, p in enumerate(guess)] + lines
    return "\n".join(lines) + "\n", true


@pytest.mark.parametrize("with_vertices", [True, False])
@pytest.mark.parametrize("seed", [0, 1])
def test_synthetic_optimum_is_near_truth(tmp_path, seed, with_vertices):
    text, true = _synthetic(np.random.default_rng(seed), with_vertices=with_vertices)
    p = tmp_path / "g.g2o"
    p.write_text("# comment\n" + text)
    g = read_g2o(p)
    assert isinstance(g, G2OGraph2D) and g.num_vertices == 30 and g.num_edges == 29 + 15
    assert g.had_vertices is with_vertices
    opt, rep = optimize_g2o(g)
    assert rep.chi2_after < rep.chi2_before
    err_before = np.linalg.norm(g.poses[:, :2] - true[:, :2], axis=1).mean()
    err_after = np.linalg.norm(opt.poses[:, :2] - true[:, :2], axis=1).mean()
    assert err_after < err_before and err_after < 0.3
    assert rep.chi2_after <= chi2(g, true) * (1 + 1e-9)  # the optimum is at least as good as the truth


def _chi2_loop(g: G2OGraph2D, kind: str) -> float:
    """χ² by a plain loop over Pose2 objects (independent of the vectorised code)."""
    lut = {int(v): k for k, v in enumerate(g.ids)}
    tot = 0.0
    for a, b, z, info in zip(g.edge_i, g.edge_j, g.measurements, g.information, strict=True):
        pi, pj = Pose2.from_array(g.poses[lut[int(a)]]), Pose2.from_array(g.poses[lut[int(b)]])
        d = Pose2.from_array(z).between(pi.between(pj))
        if kind == "g2o":
            e = d.as_array()
        else:
            import gtsam

            e = gtsam.Pose2.Logmap(gtsam.Pose2(d.x, d.y, d.theta))
        tot += float(e @ info @ e)
    return tot


@pytest.mark.parametrize("name", ["intel.g2o", "MIT.g2o", "CSAIL.g2o"])
def test_real_chi2_matches_independent(name):
    g = _real(name)
    for kind in ("log", "g2o"):
        assert chi2(g, kind=kind) == pytest.approx(_chi2_loop(g, kind), rel=1e-9)
    # and GTSAM's own error of the same factors (0.5 Σ eᵀΩe with the log-map residual)
    import gtsam

    fg = gtsam.NonlinearFactorGraph()
    vals = gtsam.Values()
    for v, p in zip(g.ids, g.poses, strict=True):
        vals.insert(int(v), gtsam.Pose2(*p))
    for a, b, z, info in zip(g.edge_i, g.edge_j, g.measurements, g.information, strict=True):
        fg.add(gtsam.BetweenFactorPose2(int(a), int(b), gtsam.Pose2(*z), gtsam.noiseModel.Gaussian.Information(info)))
    assert chi2(g) == pytest.approx(2.0 * fg.error(vals), rel=1e-7)


@pytest.mark.parametrize(
    "name,vertices,edges,ratio,max_after",
    [("intel.g2o", 1728, 2512, 0.1, 60.0), ("MIT.g2o", 808, 827, 1e-6, 1000.0), ("CSAIL.g2o", 1045, 1172, 0.01, 50.0),
     ("manhattan.g2o", 3500, 5453, 1e-5, 4000.0)],
)
def test_real_chi2_drops(name, vertices, edges, ratio, max_after):
    g = _real(name)
    assert (g.num_vertices, g.num_edges) == (vertices, edges)
    opt, rep = optimize_g2o(g, iterations=50)
    assert rep.chi2_before == pytest.approx(chi2(g))
    assert rep.chi2_after == pytest.approx(chi2(opt))
    assert rep.chi2_after < ratio * rep.chi2_before
    assert rep.chi2_after < max_after


def test_gauss_newton_agrees_with_lm():
    g = _real("intel.g2o")
    _, lm = optimize_g2o(g, method="lm")
    _, gn = optimize_g2o(g, method="gn")
    assert gn.chi2_after == pytest.approx(lm.chi2_after, rel=1e-3)


def test_write_read_roundtrip(tmp_path):
    text, _ = _synthetic(np.random.default_rng(5))
    p = tmp_path / "a.g2o"
    p.write_text(text + "FIX 0\n")
    g = read_g2o(p)
    assert g.fixed == {0}
    q = write_g2o(tmp_path / "out" / "b.g2o", g)
    h = read_g2o(q)
    np.testing.assert_allclose(h.poses, g.poses, atol=1e-7)
    np.testing.assert_allclose(h.measurements, g.measurements, atol=1e-7)
    np.testing.assert_allclose(h.information, g.information, rtol=1e-7)
    assert h.fixed == {0} and chi2(h) == pytest.approx(chi2(g), rel=1e-6)


def test_fixed_vertex_stays(tmp_path):
    text, _ = _synthetic(np.random.default_rng(7))
    p = tmp_path / "a.g2o"
    p.write_text(text + "FIX 5\n")
    g = read_g2o(p)
    opt, _ = optimize_g2o(g)
    np.testing.assert_allclose(opt.poses[5], g.poses[5], atol=1e-5)


@pytest.mark.parametrize(
    "line,needle",
    [
        ("EDGE_SE2_XY 0 1 1 2 1 0 1", "unknown tag 'EDGE_SE2_XY'"),
        ("VERTEX_XY 3 1 2", "unknown tag 'VERTEX_XY'"),
        ("EDGE_SE2 0 1 1 0 0 1 0 0", "needs"),
        ("EDGE_SE2 0 1 1 0 x 1 0 0 1 0 1", "not a number"),
        ("EDGE_SE2 0 1 1 0 0 -1 0 0 1 0 1", "positive definite"),
        ("VERTEX_SE3:QUAT 9 0 0 0 0 0 0 1", "mixes"),
        ("VERTEX_SE2 0 0 0 0", "duplicate"),
    ],
)
def test_bad_lines_name_line_and_tag(tmp_path, line, needle):
    p = tmp_path / "bad.g2o"
    p.write_text("VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\n" + line + "\n")
    with pytest.raises(LogFileError) as ei:
        read_g2o(p)
    assert ei.value.line == 3 and needle in str(ei.value) and "bad.g2o" in str(ei.value)


def test_missing_file(tmp_path):
    with pytest.raises(LogFileError, match="not found"):
        read_g2o(tmp_path / "nope.g2o")


def test_3d_graph_reads_and_optimises():
    g = _real("sphere2500.g2o")
    assert isinstance(g, G2OGraph3D) and g.num_vertices == 2500 and g.num_edges == 4949
    opt, rep = optimize_g2o(g, iterations=20)
    assert rep.chi2_after < 0.01 * rep.chi2_before
    np.testing.assert_allclose(np.linalg.norm(opt.poses[:, 3:], axis=1), 1.0, atol=1e-5)
