"""``lidarnav export`` (issue 24): every shipped learned controller as ONNX and TorchScript, equal to eager PyTorch
on inputs recorded from a simulated episode; the ONNX controller with onnxruntime alone (torch import blocked);
the package imports no torch; the extras. The wheel test (fresh venvs: ``[learning]``, and ``[onnx]`` without torch)
runs only with LIDARNAV_WHEEL_TEST=1."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")
pytest.importorskip("onnxruntime")
pytest.importorskip("onnxscript")

from typer.testing import CliRunner  # noqa: E402

from lidarnav.cli import app  # noqa: E402
from lidarnav.errors import CheckpointError, ConfigError  # noqa: E402
from lidarnav.learning.export import export_model, load_recording, record_episode  # noqa: E402
from lidarnav.learning.il_controller import SHIPPED_MODELS, WEIGHTS_DIR, ILController  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
MODELS = [n for n, f in SHIPPED_MODELS.items() if (WEIGHTS_DIR / f).is_file()]
STEPS = 12  # control steps recorded per model (1.2 s of one held-out episode)
TOL = 1e-5


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """Per shipped model: its recording, ONNX / TorchScript records, the torch controller's (raw v, ω, v, ω)."""
    d = tmp_path_factory.mktemp("export")
    out = {}
    for name in MODELS:
        rec = record_episode(name, steps=STEPS, seed=0, world="office")
        rec.save(d / f"{name}.npz")
        res = {fmt: export_model(name, fmt, d / f"{name}.{fmt}", recording=rec) for fmt in ("onnx", "torchscript")}
        out[name] = {"rec": rec, "npz": d / f"{name}.npz", "res": res, "onnx": d / f"{name}.onnx",
                     "torch_cmds": _replay(ILController(model=name, kind=None, stop_at_goal=False), rec)}
    return out


def _replay(ctl, rec) -> np.ndarray:
    """(n, 4) raw (v, ω) and clamped command of ``ctl`` on the recorded observations, in order."""
    ctl.reset()
    goal = rec.goal_object()
    rows = []
    for o in rec.observations:
        cmd = ctl.act(o, goal)
        assert "stopped" not in ctl.last_info, ctl.last_info
        rows.append((*ctl.last_info["raw"], cmd.v, cmd.omega))
    return np.asarray(rows)


def test_every_shipped_learned_controller_is_there():
    assert {"il-cnn-compact", "il-cnn-memory", "il-cnn-scan", "il-pfeiffer-compact"} <= set(MODELS)


@pytest.mark.parametrize("fmt", ["onnx", "torchscript"])
def test_export_equals_eager_on_recorded_inputs(exported, fmt):
    for name in MODELS:
        r = exported[name]["res"][fmt]
        assert r["ok"] and r["max_abs_diff"] <= TOL, (name, r)
        assert r["inputs"]["samples"] == STEPS and r["format"] == fmt and r["model"] == name
        assert r["max_abs_output"] > 1e-3  # the outputs compared are real commands, not all zeros
        assert Path(r["file"]).stat().st_size == r["bytes"] > 100_000


def test_recorded_inputs_are_the_controllers_inputs(exported):
    """The recording is a real episode: distinct inputs (the robot moved), memory / scan points in the input."""
    for name in MODELS:
        rec = exported[name]["rec"]
        ctl = ILController(model=name, kind=None, jit=False)
        c = ctl.model.config
        shape = (c.input_points, 3) if ctl.kind == "navcnn" else (c.n_beams,)
        assert rec.inputs.shape == (STEPS, *shape) and rec.targets.shape == (STEPS, 3)
        assert len({hash(x.tobytes()) for x in rec.inputs}) == STEPS
        assert np.isfinite(rec.targets).all()
        back = load_recording(exported[name]["npz"])
        np.testing.assert_array_equal(back.inputs, rec.inputs)
        assert len(back.observations) == STEPS and back.goal == rec.goal


def test_onnx_controller_runs_without_torch(exported, tmp_path):
    """The ONNX controllers run in a process where ``import torch`` fails; their commands on the recorded
    observations (memory carried step to step) equal the torch controllers'."""
    jobs = {name: (str(e["onnx"]), str(e["npz"])) for name, e in exported.items()}
    out = tmp_path / "onnx_cmds.json"
    script = textwrap.dedent(f"""
        import json, sys
        sys.modules["torch"] = None  # any import of torch now raises ImportError
        from lidarnav.learning.export import load_recording
        from lidarnav.learning.il_controller import ILController
        res = {{}}
        for name, (onnx_file, npz) in {jobs!r}.items():
            rec = load_recording(npz)
            ctl = ILController(model=onnx_file, kind=None, stop_at_goal=False)
            assert ctl.backend == "onnx"
            ctl.reset()
            goal = rec.goal_object()
            rows = []
            for o in rec.observations:
                cmd = ctl.act(o, goal)
                rows.append([*ctl.last_info["raw"], cmd.v, cmd.omega])
            res[name] = rows
        assert sys.modules["torch"] is None
        assert not [m for m in sys.modules if m.startswith("torch.")]
        open({str(out)!r}, "w").write(json.dumps(res))
    """)
    p = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert p.returncode == 0, p.stderr[-3000:]
    got = json.loads(out.read_text())
    for name, e in exported.items():
        diff = np.abs(np.asarray(got[name]) - e["torch_cmds"])
        assert diff.max() <= TOL, (name, diff.max(axis=0))


def test_onnx_backend_by_option_and_errors(exported, tmp_path):
    e = exported["il-pfeiffer-compact"]
    ctl = ILController(model=str(e["onnx"]), kind="pfeiffer")
    assert ctl.backend == "onnx" and ctl.meta["model"] == "il-pfeiffer-compact"
    assert ctl.meta["weights_sha256"] == e["res"]["onnx"]["weights_sha256"]
    with pytest.raises(CheckpointError, match="expected 'navcnn'"):
        ILController(model=str(e["onnx"]), kind="navcnn")
    with pytest.raises(CheckpointError, match="does not exist"):
        ILController(model=str(tmp_path / "missing.onnx"))
    with pytest.raises(ConfigError, match="backend"):
        ILController(model="il-cnn-compact", backend="tensorrt")
    # an ONNX file that lidarnav did not write: no metadata, refused with the reason
    import onnx
    from onnx import TensorProto, helper

    g = helper.make_graph([helper.make_node("Identity", ["x"], ["y"])], "g",
                          [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1])],
                          [helper.make_tensor_value_info("y", TensorProto.FLOAT, [1])])
    foreign = tmp_path / "foreign.onnx"
    onnx.save(helper.make_model(g, opset_imports=[helper.make_opsetid("", 18)], ir_version=10), foreign)
    with pytest.raises(CheckpointError, match="not written by"):
        ILController(model=str(foreign), kind=None)
    garbage = tmp_path / "garbage.onnx"
    garbage.write_bytes(b"not an onnx file")
    with pytest.raises(CheckpointError, match="cannot load"):
        ILController(model=str(garbage), kind=None)


def test_onnx_controller_stops_on_bad_input(exported):
    """The safety rules are the torch controller's: no cloud, a non-finite pose -> stop with the reason."""
    from lidarnav.planning.base import Goal, Observation

    ctl = ILController(model=str(exported["il-cnn-compact"]["onnx"]))
    cmd = ctl.act(Observation(t=0.0, pose=(0.0, 0.0, 0.0)), Goal(3.0, 0.0))
    assert (cmd.v, cmd.omega) == (0.0, 0.0) and "no 3D cloud" in ctl.last_info["stopped"]
    cmd = ctl.act(Observation(t=0.0, pose=(float("nan"), 0.0, 0.0)), Goal(3.0, 0.0))
    assert "non-finite pose" in ctl.last_info["stopped"]


def test_cli_export_json_last_line(tmp_path):
    f = tmp_path / "pf.onnx"
    res = CliRunner().invoke(app, ["export", "--model", "il-pfeiffer-compact", "--format", "onnx", "-o", str(f),
                                   "--steps", "4", "--json"])
    assert res.exit_code == 0, res.output
    rec = json.loads(res.output.strip().splitlines()[-1])
    assert rec["max_abs_diff"] <= TOL and rec["format"] == "onnx" and rec["model"] == "il-pfeiffer-compact"
    assert rec["file"] == str(f) and f.is_file() and rec["inputs"]["samples"] == 4
    bad = CliRunner().invoke(app, ["export", "--model", "il-cnn-compact", "--format", "tflite", "-o", str(f)])
    assert bad.exit_code == 2 and "format must be one of" in bad.output
    assert CliRunner().invoke(app, ["export", "--help"]).exit_code == 0
    assert "--quick" in CliRunner().invoke(app, ["demo", "--help"]).output


def test_import_lidarnav_and_classic_stack_load_no_torch():
    script = textwrap.dedent("""
        import sys
        import lidarnav, lidarnav.cli, lidarnav.learning, lidarnav.learning.il_controller, lidarnav.learning.export
        import lidarnav.learning.onnx_net, lidarnav.navigation.navigator, lidarnav.planning.dwa, lidarnav.eval.il_eval
        loaded = sorted(m for m in sys.modules if m == "torch" or m.startswith(("torch.", "onnx")))
        assert not loaded, loaded
    """)
    p = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert p.returncode == 0, p.stderr[-3000:]


def test_extras():
    """torch is a ``learning`` extra, not a core dependency; dev pulls learning, onnx and export."""
    proj = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    core = " ".join(proj["dependencies"])
    assert "torch" not in core and "onnx" not in core
    extra = proj["optional-dependencies"]
    assert extra["learning"] == ["torch==2.13.0"]
    assert any(r.startswith("onnxruntime==") for r in extra["onnx"])
    assert {"lidarnav[learning,onnx]"} <= set(extra["export"])
    assert any(r.startswith("onnxscript==") for r in extra["export"])
    self_refs = [r for r in extra["dev"] if r.startswith("lidarnav[")]
    pulled = {x.strip() for r in self_refs for x in r[len("lidarnav["):-1].split(",")}
    assert {"learning", "onnx", "export"} <= pulled, extra["dev"]
    assert any(r.startswith("build") for r in extra["dev"])


# ---------------------------------------------------------------------------------------------------------
# the wheel in a fresh venv (minutes: venv + numpy/scipy/numba/gtsam/ray/torch install); LIDARNAV_WHEEL_TEST=1
# ---------------------------------------------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.skipif(os.environ.get("LIDARNAV_WHEEL_TEST") != "1", reason="set LIDARNAV_WHEEL_TEST=1 (minutes)")
def test_wheel_installs_and_runs(tmp_path):
    import zipfile

    t0 = time.perf_counter()

    def run(*cmd, timeout=1800, **kw):
        p = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=timeout, **kw)
        assert p.returncode == 0, f"{cmd}: {p.stdout[-2000:]}\n{p.stderr[-3000:]}"
        return p.stdout

    import shutil

    # build from a copy of the sources: no build/ or egg-info left in the working tree
    src = tmp_path / "src"
    shutil.copytree(ROOT / "lidarnav", src / "lidarnav", ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    for f in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy(ROOT / f, src / f)
    dist = tmp_path / "dist"
    run(sys.executable, "-m", "build", "--wheel", "--outdir", dist, src, cwd=tmp_path)
    (wheel,) = dist.glob("lidarnav-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    for name, f in SHIPPED_MODELS.items():
        if (WEIGHTS_DIR / f).is_file():
            for suffix in (".pt", ".json"):
                assert f"lidarnav/learning/weights/{name}{suffix}" in names
    assert not [n for n in names if n.startswith(("tests/", "out/", "data/", "benchmarks/", "docs/"))], names[:20]
    assert "lidarnav/cli.py" in names and "lidarnav/learning/onnx_net.py" in names
    venv = tmp_path / "venv"
    run(sys.executable, "-m", "venv", venv)
    py, cli = venv / "bin" / "python", venv / "bin" / "lidarnav"
    run(py, "-m", "pip", "install", "--quiet", f"{wheel}[learning]", cwd=tmp_path)
    work = tmp_path / "run"
    work.mkdir()
    env = {**os.environ, "MPLBACKEND": "Agg"}
    out = run(cli, "demo", "--quick", "--out", work / "out", cwd=work, env=env)
    assert "reached" in out and "il-cnn (il-cnn-compact)" in out, out[-2000:]
    out = run(cli, "eval", "il", "--model", "il-cnn-compact", "--kinds", "office", "--episodes", "1", "--json",
              cwd=work, env=env)
    assert json.loads(out.strip().splitlines()[-1])["episodes"] == 1
    # the runtime extra alone: no torch in that venv, the exported controller drives an episode with onnxruntime
    onnx_file = tmp_path / "il-cnn-compact.onnx"
    assert export_model("il-cnn-compact", "onnx", onnx_file, steps=5)["ok"]
    lean = tmp_path / "venv-onnx"
    run(sys.executable, "-m", "venv", lean)
    run(lean / "bin" / "python", "-m", "pip", "install", "--quiet", f"{wheel}[onnx]", cwd=tmp_path)
    p = subprocess.run([lean / "bin" / "python", "-c", "import torch"], capture_output=True, text=True)
    assert p.returncode != 0 and "No module named 'torch'" in p.stderr
    out = run(lean / "bin" / "lidarnav", "eval", "il", "--controller", "il-cnn", "--model", onnx_file, "--kinds",
              "office", "--episodes", "1", "--json", cwd=work, env=env)
    assert json.loads(out.strip().splitlines()[-1])["episodes"] == 1
    print(f"wheel test: {time.perf_counter() - t0:.0f} s")
