"""The cost of motion distortion: a full LiDAR scan with it off, against an earlier
revision's LiDAR (the anchor) on the same beams, and with it on, in one run.

Run: ``python bench/bench_motion.py [--against 7ca1f6f] [--repeat 40]`` (prints Markdown;
run it in a git checkout, on an idle machine).

The default world with a VLP-16 (16 x 1800). Rows, interleaved round by round, medians:

* anchor: ``Lidar.scan`` of revision ``--against`` (every beam from one pose);
* off: ``World.scan()`` with ``lidar.motion_distortion: false`` (the default);
* on: ``World.scan()`` with it on, the robot driving at 1 m/s and 1 rad/s: the per-column
  poses (interpolated, composed with the mount), the cast and the deskewed points;
* the env's mapper input from that scan (``envs.maps.sweep_input``), off and on.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from offroad.sim.config import LidarConfig, WorldConfig
from offroad.sim.world import World

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_ground_truth import load_revision  # noqa: E402


def main() -> None:
    from offroad.envs.maps import sweep_input

    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--against", default="7ca1f6f")
    parser.add_argument("--repeat", type=int, default=40)
    args = parser.parse_args()
    anchor_mod = load_revision(args.against, "sim/lidar.py")
    off = World(WorldConfig(lidar=LidarConfig(motion_distortion=False)))
    on = World(WorldConfig(lidar=LidarConfig(motion_distortion=True)))
    for w in (off, on):
        for _ in range(5):
            w.step(1.0, 1.0)
    lid = off.lidar
    anchor = anchor_mod.Lidar(
        lid.pattern,
        lid.caster,
        range_noise=lid.range_noise,
        dropout=lid.dropout,
        porosity=lid.porosity,
        min_range=lid.min_range,
        rng=np.random.default_rng(0),
        convex=lid.convex,
    )
    pose = off.sensor_pose()
    states = (off.robot_state(), on.robot_state())
    timers = {
        "anchor": lambda: anchor.scan(*pose),
        "off": off.scan,
        "on": on.scan,
        "input off": lambda: sweep_input(off, scan_off, states[0]),
        "input on": lambda: sweep_input(on, scan_on, states[1]),
    }
    scan_off, scan_on = off.scan(), on.scan()
    t = {k: [] for k in timers}
    for _ in range(args.repeat):
        for k, fn in timers.items():
            t0 = time.perf_counter()
            fn()
            t[k].append(time.perf_counter() - t0)
    ms = {k: 1e3 * float(np.median(v)) for k, v in t.items()}
    print(f"| VLP-16 16 x 1800, default world | median of {args.repeat} [ms] |")
    print("|---|---|")
    print(f"| scan, revision {args.against} (anchor) | {ms['anchor']:.2f} |")
    print(f"| scan, motion distortion off | {ms['off']:.2f} ({ms['off'] / ms['anchor']:.2f}x) |")
    print(f"| scan, motion distortion on | {ms['on']:.2f} (+{ms['on'] - ms['off']:.2f}) |")
    print(f"| mapper input, off | {ms['input off']:.2f} |")
    print(f"| mapper input, on (deskewed points) | {ms['input on']:.2f} |")
    moved = np.linalg.norm(scan_on.column_origins_world[0] - scan_on.column_origins_world[-1])
    print(f"\nsensor moved {moved:.3f} m over the sweep")


if __name__ == "__main__":
    main()
