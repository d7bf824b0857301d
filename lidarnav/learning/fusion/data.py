"""Paper 002's demonstrations: an expert drives laps of ``corridor_loop`` floors; camera + range image + PWM %.

**Expert** (our classic stack's pure pursuit, in place of the paper's human teleoperator): constant v = 0.5 m/s,
the carrot ``lookahead`` (0.5 m) ahead on the floor's centre line (``scene.meta["loop"]``, closed), curvature
κ = 2y / (x² + y²) of the carrot in the base frame, ω = v·κ, recorded as the differential PWM % of that
steady-state yaw rate (:func:`lidarnav.sim.pwm.omega_to_pwm`, the paper's sign: + = right turn), sent as
``Command(v, pwm_to_omega(pwm))`` through the :class:`~lidarnav.sim.pwm.PwmActuator` (lag ``tau``) and the
realism layer (latency, motor lag, slip; the robot's preset). Like the paper-000 demonstrator the expert uses the
ground-truth pose (a teleoperator who sees the robot); the learned controllers get only the two sensors.
Each world is driven one lap counter-clockwise (left turns, and right turns at the notches) and one lap
clockwise, so left and right turns balance over the set.

**Samples** (at the 10 Hz control rate, read as the robot would: the camera frame and the VLP-16 sweep at the
state ``scan_delay`` ago): ``camera`` u1 (N, 3, 120, 160) (the simulator's ``Camera``, 72° hfov as §5.2),
``lidar`` f2 (N, 1, 900, 16) (the front 180° of the ``Lidar3D`` VLP-16 sweep, columns 450..1349 of its
range image = :func:`~lidarnav.perception.projection.front_range_image`'s layout; metres, no return = 0),
``pwm`` f4 (N,) the label, ``pose`` f8 (N, 3) ground truth, ``t`` f4, ``direction`` i1 (+1 ccw, -1 cw),
``wall_left`` / ``wall_right`` f4 (N,): ground-truth distances to the nearest solid left / right (for the lap
metrics). ``straight_keep``: the fraction of samples with |pwm| <= 10 % that are kept, so that straights,
left and right turns come in comparable amounts as in the paper (which balanced them by hand); the sample count
per world follows from it.

**Train / test**: the training floors are ``corridor_loop`` worlds from :func:`world_seed` (``seed`` x 10^6 + i,
widths 1.6-2.4 m, 5-8 tiles), the held-out set other floors (:func:`test_world_seed`, >= 10^9, widths 1.8-2.6 m
and 4-9 tiles): a different corridor environment as §6.1 asks.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from lidarnav.errors import CheckpointError, ConfigError
from lidarnav.fileio import atomic_write_bytes, atomic_write_text

__all__ = [
    "ExpertLoopConfig",
    "LoopFollower",
    "collect_fusion",
    "drive_laps",
    "load_fusion_data",
    "test_world_seed",
    "world_params",
    "world_seed",
]

TRAIN_PARAMS = {"width_range": (1.6, 2.4), "tiles_range": (5, 8)}
TEST_PARAMS = {"width_range": (1.8, 2.6), "tiles_range": (4, 9)}
FIELDS = ("camera", "lidar", "pwm", "pose", "t", "direction", "wall_left", "wall_right")
MANIFEST = "manifest.json"
FORMAT = "lidarnav-fusion-data-v1"


def world_seed(seed: int, index: int) -> int:
    return int(seed) * 1_000_000 + int(index)


def test_world_seed(seed: int, index: int) -> int:
    return 1_000_000_000 + int(seed) * 1_000 + int(index)


def world_params(split: str) -> dict:
    if split not in ("train", "test"):
        raise ConfigError(f"split must be 'train' or 'test', got {split!r}")
    return dict(TRAIN_PARAMS if split == "train" else TEST_PARAMS)


@dataclass(frozen=True)
class ExpertLoopConfig:
    robot: str = "p3dx"
    v: float = 0.5  # m/s, constant (§5.2)
    lookahead: float = 0.5  # m
    tau: float = 0.25  # s: PwmActuator time constant
    dt: float = 0.1
    straight_keep: float = 0.12
    realism: bool = True
    max_lap_time: float = 600.0  # s

    def __post_init__(self) -> None:
        if not (self.v > 0 and self.lookahead > 0 and self.dt > 0 and 0 < self.straight_keep <= 1):
            raise ConfigError(f"ExpertLoopConfig out of range: {self}")


class LoopFollower:
    """Pure pursuit on a closed polyline; ``direction`` +1 = the loop's (counter-clockwise) order, -1 reversed."""

    def __init__(self, loop, direction: int = 1, lookahead: float = 0.5) -> None:
        pts = np.asarray(loop, float)
        if pts.ndim != 2 or pts.shape[0] < 3 or pts.shape[1] != 2:
            raise ConfigError(f"loop must be (K >= 3, 2) points, got {pts.shape}")
        if direction < 0:
            pts = np.concatenate([pts[:1], pts[:0:-1]])
        self.pts = pts
        seg = np.diff(np.vstack([pts, pts[:1]]), axis=0)
        self.seg_len = np.hypot(seg[:, 0], seg[:, 1])
        self.cum = np.concatenate([[0.0], np.cumsum(self.seg_len)])
        self.length = float(self.cum[-1])
        self.lookahead = float(lookahead)
        self.s = 0.0  # progress along the loop (m, unwrapped: laps = s / length)

    def point(self, s: float) -> np.ndarray:
        s = s % self.length
        i = min(int(np.searchsorted(self.cum, s, side="right")) - 1, len(self.seg_len) - 1)
        f = (s - self.cum[i]) / max(self.seg_len[i], 1e-12)
        a, b = self.pts[i], self.pts[(i + 1) % len(self.pts)]
        return a + f * (b - a)

    def project(self, x: float, y: float, window: float = 2.0) -> float:
        """Progress of the nearest loop point within ``window`` m ahead / behind the last one (unwrapped)."""
        cand = self.s + np.linspace(-0.5 * window, window, 61)
        d = [math.hypot(*(self.point(c) - (x, y))) for c in cand]
        self.s = float(max(self.s, cand[int(np.argmin(d))]))
        return self.s

    def omega(self, x: float, y: float, th: float, v: float) -> float:
        self.project(x, y)
        cx, cy = self.point(self.s + self.lookahead) - (x, y)
        c, s = math.cos(th), math.sin(th)
        xr, yr = c * cx + s * cy, -s * cx + c * cy
        return v * 2.0 * yr / max(xr * xr + yr * yr, 1e-6)


def front_image(range_image: np.ndarray) -> np.ndarray:
    """(1, 900, 16) f4 from a Lidar3D (16, 1800) range image: the front 180°, metres, no return = 0."""
    ri = np.asarray(range_image, np.float32)
    n = ri.shape[1]
    img = ri[:, n // 4 : n - n // 4].T[None]
    return np.where(np.isfinite(img), img, 0.0).astype(np.float32)


def camera_chw(rgb: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(rgb).transpose(2, 0, 1))


def side_walls(sim, x: float, y: float, th: float, max_range: float = 5.0) -> tuple[float, float]:
    """Ground-truth minimum distance (m) from the robot centre to the solids on its left (azimuths 20°..160°) and
    on its right (-160°..-20°), planar rays at 0.3 m height, capped at ``max_range``: Tables 5-6's "minimum
    distances to the wall" (the paper took them from the LiDAR; the judge here uses the true world)."""
    from lidarnav.sensors.raycast import RayFan, cast_fan

    fan = _SIDE_FAN.get(max_range)
    if fan is None:
        az = np.radians(np.linspace(20.0, 160.0, 29))
        fan = _SIDE_FAN[max_range] = RayFan(np.concatenate([az, -az]), 0.0, max_range)
    s, _, _ = cast_fan(sim.packed, 0, np.array([[x, y, 0.3, th]]), fan)
    d = np.minimum(np.where(np.isfinite(s[0]), s[0], max_range), max_range)
    return float(d[:29].min()), float(d[29:].min())


_SIDE_FAN: dict = {}


def make_sim(scene, config: ExpertLoopConfig, seed: int):
    from lidarnav.sim.pwm import PwmActuator
    from lidarnav.sim.realism import realism_config
    from lidarnav.sim.simulator import Simulator

    real = realism_config(config.robot, None, seed) if config.realism else None
    act = PwmActuator(config.tau, config.dt)
    return Simulator(scene, config.robot, {}, config.dt, record=False, realism=real, actuator=act)


@dataclass
class Sensors:
    """The robot's camera and VLP-16, read at a (delayed) state like the simulator's ``observe``."""

    seed: int = 0
    camera: object = field(init=False)
    lidar: object = field(init=False)

    def __post_init__(self) -> None:
        from lidarnav.sensors.camera import Camera, CameraConfig
        from lidarnav.sensors.lidar import Lidar3D, Lidar3DConfig

        self.camera = Camera(CameraConfig(seed=self.seed, noise_std=2.0))
        self.lidar = Lidar3D(Lidar3DConfig(seed=self.seed + 1, noise_std=0.01))

    def read(self, sim) -> tuple[np.ndarray, np.ndarray]:
        st = sim.state
        if sim.realism is not None and sim.realism.scan_delay > 0:
            st = sim.state_at(st.t - sim.realism.scan_delay)
        rgb = self.camera.read(sim.packed, 0, st)
        scan = self.lidar.read(sim.packed, 0, st)
        return camera_chw(rgb), front_image(scan.range_image)


def drive_laps(scene, config: ExpertLoopConfig, seed: int, direction: int, record: bool = True) -> dict:
    """One expert lap in ``direction``; the kept samples (see ``straight_keep``) and the lap's outcome."""
    from lidarnav.geometry import Pose2
    from lidarnav.robot import Command
    from lidarnav.sim.pwm import omega_to_pwm, pwm_to_omega

    sim = make_sim(scene, config, seed)
    fol = LoopFollower(scene.meta["loop"], direction, config.lookahead)
    p0, p1 = fol.pts[0], fol.pts[1]
    sim.reset(Pose2(float(p0[0]), float(p0[1]), math.atan2(p1[1] - p0[1], p1[0] - p0[0])), None, seed)
    sim.actuator.reset()
    sensors = Sensors(seed)
    rng = np.random.default_rng([seed, 2 + direction])
    wmax = sim.robot.max_omega
    out: dict[str, list] = {k: [] for k in FIELDS}
    walls = []
    steps = int(config.max_lap_time / config.dt)
    collided = False
    for _ in range(steps):
        st = sim.state
        pwm = float(np.clip(omega_to_pwm(fol.omega(st.x, st.y, st.theta, config.v), wmax), -100, 100))
        walls.append(side_walls(sim, st.x, st.y, st.theta))
        if record and (abs(pwm) > 10.0 or rng.random() < config.straight_keep):
            cam, lid = sensors.read(sim)
            for k, v in zip(
                FIELDS,
                (cam, lid.astype(np.float16), pwm, (st.x, st.y, st.theta), st.t, direction, *walls[-1]),
                strict=True,
            ):
                out[k].append(v)
        res = sim.step(Command(config.v, pwm_to_omega(pwm, wmax)))
        if res.collided:
            collided = True
            break
        if fol.s >= fol.length:
            break
    w = np.asarray(walls, float).reshape(-1, 2)
    arrays = {
        "camera": np.asarray(out["camera"], np.uint8).reshape(-1, 3, 120, 160),
        "lidar": np.asarray(out["lidar"], np.float16).reshape(-1, 1, 900, 16),
        "pwm": np.asarray(out["pwm"], np.float32),
        "pose": np.asarray(out["pose"], np.float64).reshape(-1, 3),
        "t": np.asarray(out["t"], np.float32),
        "direction": np.asarray(out["direction"], np.int8),
        "wall_left": np.asarray(out["wall_left"], np.float32),
        "wall_right": np.asarray(out["wall_right"], np.float32),
    }
    return {
        "arrays": arrays,
        "completed": bool(fol.s >= fol.length and not collided),
        "collided": collided,
        "lap_length_m": fol.length,
        "time_s": float(sim.state.t),
        "wall_std_left_m": float(w[:, 0].std()) if len(w) else math.nan,
        "wall_std_right_m": float(w[:, 1].std()) if len(w) else math.nan,
    }


def _shard_task(spec: dict) -> dict:
    """Runner task: both laps of one world -> one .npz shard; returns its summary."""
    from lidarnav.world.generators import generate

    cfg = ExpertLoopConfig(**spec["expert"])
    scene = generate("corridor_loop", spec["world_seed"], **world_params(spec["split"]))
    parts, laps = [], []
    for d in (1, -1):
        r = drive_laps(scene, cfg, spec["world_seed"], d)
        parts.append(r.pop("arrays"))
        laps.append(r)
    arrays = {k: np.concatenate([p[k] for p in parts]) for k in FIELDS}
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    data = buf.getvalue()
    path = Path(spec["out"]) / spec["file"]
    atomic_write_bytes(path, data)
    return {
        "file": spec["file"],
        "world_seed": spec["world_seed"],
        "samples": int(arrays["pwm"].shape[0]),
        "sha256": hashlib.sha256(data).hexdigest(),
        "laps": laps,
    }


def collect_fusion(
    out,
    worlds: int,
    seed: int,
    split: str = "train",
    expert: ExpertLoopConfig | None = None,
    workers: int = 1,
    backend: str = "local",
    progress: bool = True,
) -> dict:
    """Expert laps on ``worlds`` floors -> ``out/*.npz`` + ``manifest.json`` (resumable: ``records.jsonl``)."""
    from lidarnav.eval.runner import run_tasks

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    exp = asdict(expert or ExpertLoopConfig())
    seeds = [(world_seed if split == "train" else test_world_seed)(seed, i) for i in range(worlds)]
    tasks = [
        {
            "key": f"{split}/{ws}",
            "world_seed": ws,
            "split": split,
            "expert": exp,
            "out": str(out),
            "file": f"loop_{ws}.npz",
        }
        for ws in seeds
    ]
    recs = run_tasks(
        tasks,
        _shard_task,
        backend=backend,
        workers=workers,
        record_file=out / "records.jsonl",
        header={"expert": exp, "split": split},
        progress=progress,
        desc="fusion laps",
    )
    pwm = np.concatenate([np.load(out / r["file"])["pwm"] for r in recs]) if recs else np.zeros(0)
    manifest = {
        "format": FORMAT,
        "split": split,
        "seed": seed,
        "world_kind": "corridor_loop",
        "world_params": world_params(split),
        "expert": exp,
        "shards": [{k: r[k] for k in ("file", "world_seed", "samples", "sha256")} for r in recs],
        "samples": int(pwm.size),
        "classes": {
            "left": int((pwm < -10).sum()),
            "straight": int((np.abs(pwm) <= 10).sum()),
            "right": int((pwm > 10).sum()),
        },
        "expert_laps": [lap for r in recs for lap in r["laps"]],
    }
    atomic_write_text(out / MANIFEST, json.dumps(manifest, indent=1) + "\n")
    return manifest


def load_fusion_data(directory, limit: int | None = None) -> dict[str, np.ndarray]:
    """All shards of a manifest (sha256 checked), concatenated; ``CheckpointError`` naming a bad shard."""
    d = Path(directory)
    mp = d / MANIFEST
    if not mp.is_file():
        raise CheckpointError(f"{d}: no {MANIFEST} (collect with `lidarnav dataset fusion`)")
    man = json.loads(mp.read_text(encoding="utf-8"))
    if man.get("format") != FORMAT:
        raise CheckpointError(f"{mp}: format {man.get('format')!r}, expected {FORMAT!r}")
    parts = []
    for sh in man["shards"]:
        p = d / sh["file"]
        data = p.read_bytes() if p.is_file() else b""
        if hashlib.sha256(data).hexdigest() != sh["sha256"]:
            raise CheckpointError(f"{p}: missing or sha256 differs from {MANIFEST}")
        z = np.load(io.BytesIO(data))
        missing = [k for k in FIELDS if k not in z.files]
        if missing:
            raise CheckpointError(f"{p}: missing field(s) {missing}")
        parts.append({k: z[k] for k in FIELDS})
    out = {k: np.concatenate([p[k] for p in parts]) for k in FIELDS}
    if limit is not None:
        out = {k: v[:limit] for k, v in out.items()}
    out["manifest_sha256"] = np.array(hashlib.sha256(mp.read_bytes()).hexdigest())
    return out
