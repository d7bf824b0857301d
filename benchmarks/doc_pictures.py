"""The pictures of docs/ECOSYSTEM.md ("Using lidarnav from ROS 2 / Foxglove / a cluster"), made by the commands the page
describes, so they show what a user gets.

    python benchmarks/doc_pictures.py --out docs/img

1. ``bag_contents.png``: ``lidarnav record --world office --seed 3 --controller dwa`` writes an MCAP bag; the bag is
   read back with lidarnav's own ROS 2 reader (``lidarnav.io.ros2bag.messages`` + ``ros2_msgs``) and drawn: the last
   ``/map`` (the robot's sensed costmap), ``/plan``, the ``/odom``-chained estimate (``map -> odom`` TF composed
   with ``/odom``), ``/ground_truth/odom``, one ``/scan`` placed at the estimated pose, and the last
   ``/camera/image_raw``. This is the content Foxglove's 3D and Image panels show; it is drawn with matplotlib, not
   a Foxglove screenshot (no display here).
2. ``suite_report.png``: ``lidarnav bench suite`` on a tiny suite (2 kinds x 1 seed x 2 controllers x 2 faults x 1
   episode) through the runner (local processes; ``--ray`` gives the same records), its ``report.html`` opened in
   headless Chromium and screenshotted (skipped with a message when Chromium is not installed).

Prints one JSON line: the files written and the commands run.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np


def _lidarnav(*args: str) -> list[str]:
    exe = Path(sys.executable).with_name("lidarnav")  # the console script of this environment
    return [str(exe) if exe.exists() else "lidarnav", *args]


def bag_picture(work: Path, out_png: Path) -> dict:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from lidarnav.io import ros2_msgs as rm
    from lidarnav.io.ros2bag import messages

    bag = work / "run.mcap"
    cmd = _lidarnav("record", "--world", "office", "--seed", "3", "--controller", "dwa", "--out", str(bag), "--json")
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    grid = plan = image = None
    odom, truth, scans, m2o = [], [], [], []
    for topic, _, t, msg in messages(bag, ["/map", "/plan", "/odom", "/ground_truth/odom", "/scan", "/tf",
                                           "/camera/image_raw"]):
        if topic == "/map":
            grid = rm.grid_from_msg(msg)
        elif topic == "/plan" and plan is None:
            plan = rm.path_from_msg(msg)
        elif topic == "/odom":
            odom.append((t, rm.odometry_from_msg(msg).pose))
        elif topic == "/ground_truth/odom":
            truth.append(rm.odometry_from_msg(msg).pose)
        elif topic == "/scan":
            scans.append((t, rm.laserscan_from_msg(msg)))
        elif topic == "/tf":
            for parent, child, v in rm.tf_edges(msg):
                if (parent, child) == ("map", "odom"):
                    c, s = np.cos(v[3]), np.sin(v[3])
                    m2o.append((t, np.array([[c, -s, v[0]], [s, c, v[1]], [0.0, 0.0, 1.0]])))
        elif topic == "/camera/image_raw":
            image = rm.image_from_msg(msg)
    if grid is None or not odom or not scans:
        raise RuntimeError(f"{bag}: the recording lacks /map, /odom or /scan")

    def corr_at(t: float) -> np.ndarray:
        past = [T for (tt, T) in m2o if tt <= t + 1e-9]
        return past[-1] if past else np.eye(3)

    def in_map(t: float, pose) -> np.ndarray:
        T = corr_at(t)
        c, s = np.cos(pose[2]), np.sin(pose[2])
        P = np.array([[c, -s, pose[0]], [s, c, pose[1]], [0.0, 0.0, 1.0]])
        M = T @ P
        return np.array([M[0, 2], M[1, 2], np.arctan2(M[1, 0], M[0, 0])])

    est = np.array([in_map(t, p) for t, p in odom])
    truth = np.asarray(truth)
    fig = plt.figure(figsize=(11, 5.2), dpi=100)
    ax = fig.add_axes([0.04, 0.08, 0.58, 0.84])
    h, w = grid.data.shape
    r = grid.resolution
    ox, oy = grid.origin[0], grid.origin[1]
    img = np.where(grid.data < 0, 0.78, 1.0 - np.clip(grid.data, 0, 100) / 100.0)
    ax.imshow(img, cmap="gray", vmin=0, vmax=1, origin="lower", extent=(ox, ox + w * r, oy, oy + h * r))
    if plan is not None and len(plan):
        ax.plot(plan[:, 0], plan[:, 1], "-", color="tab:green", lw=1.5, label="/plan (first)")
    ax.plot(truth[:, 0], truth[:, 1], "-", color="k", lw=1.0, label="/ground_truth/odom")
    ax.plot(est[:, 0], est[:, 1], "--", color="tab:blue", lw=1.2, label="map->odom + /odom (estimate)")
    k = len(scans) // 2
    t_s, scan = scans[k]
    j = int(np.argmin([abs(t - t_s) for t, _ in odom]))
    x, y, th = est[j]
    ok = np.isfinite(scan.ranges) & (scan.ranges < scan.range_max)
    a = scan.angles[ok] + th
    ax.scatter(x + scan.ranges[ok] * np.cos(a), y + scan.ranges[ok] * np.sin(a), s=2, color="tab:red",
               label=f"/scan at t = {t_s:.1f} s")
    known = np.argwhere(grid.data >= 0)
    if len(known):  # the part of the map the robot has seen, with a margin
        (r0, c0), (r1, c1) = known.min(axis=0), known.max(axis=0)
        ax.set_xlim(ox + c0 * r - 1.0, ox + (c1 + 1) * r + 1.0)
        ax.set_ylim(oy + r0 * r - 1.0, oy + (r1 + 1) * r + 1.0)
    ax.set_aspect("equal")
    ax.legend(loc="lower left", fontsize=7, framealpha=0.9)
    ax.set_title(f"{bag.name} read back: /map (the robot's own costmap), paths, one scan", fontsize=9)
    if image is not None:
        ax2 = fig.add_axes([0.65, 0.25, 0.33, 0.5])
        ax2.imshow(image)
        ax2.set_axis_off()
        ax2.set_title("/camera/image_raw (last)", fontsize=9)
    fig.savefig(out_png)
    plt.close(fig)
    return {"command": " ".join(["lidarnav", *cmd[1:]]), "scans": len(scans), "odom": len(odom)}


SUITE = """# the picture of docs/ECOSYSTEM.md: 2 kinds x 1 seed x 2 controllers x 2 faults x 1 episode = 8 episodes
name: doc_picture
worlds: {kinds: [office, cluttered], seeds: [11]}
controllers: [dwa, pure-pursuit]
faults: [none, lidar_dropout_50]
episodes_per_cell: 1
"""


def suite_picture(work: Path, out_png: Path) -> dict:
    suite = work / "doc_picture.yaml"
    suite.write_text(SUITE)
    cmd = _lidarnav("bench", "suite", str(suite), "--out", str(work / "suite"), "--workers", "2", "--json")
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        return {"skipped": "chromium not installed (make sysdeps)"}
    shot = work / "report.png"
    subprocess.run([chromium, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
                    "--disable-background-networking", "--disable-component-update", "--disable-sync",
                    f"--user-data-dir={work / 'profile'}", f"--screenshot={shot}", "--window-size=1100,1400",
                    (work / "suite" / "report.html").resolve().as_uri()], check=True, capture_output=True,
                   timeout=180)
    from PIL import Image

    Image.open(shot).convert("RGB").save(out_png, optimize=True)
    return {"command": " ".join(["lidarnav", *cmd[1:]])}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("docs/img"))
    a = p.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    res = {}
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        res["bag_contents.png"] = bag_picture(work, a.out / "bag_contents.png")
        res["suite_report.png"] = suite_picture(work, a.out / "suite_report.png")
    print(json.dumps(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
