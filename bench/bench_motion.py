"""The cost of motion distortion: a full LiDAR scan with it off, against an earlier
revision's LiDAR (the anchor) on the same beams, and with it on, in one run.

Run: ``python bench/bench_motion.py [--against 7ca1f6f] [--mapper-against 555a002]
[--repeat 40]`` (prints Markdown; run it in a git checkout, on an idle machine).

The default world with a VLP-16 (16 x 1800). Rows, interleaved round by round, medians:

* anchor: ``Lidar.scan`` of revision ``--against`` (every beam from one pose);
* off: ``World.scan()`` with ``lidar.motion_distortion: false`` (the default);
* on: ``World.scan()`` with it on, the robot driving at 1 m/s and 1 rad/s: the per-column
  poses (interpolated, composed with the mount), the cast and the deskewed points;
* the env's mapper input from that scan (``envs.maps.sweep_input``), off and on.

Then ``Mapper.update`` (the env's default ``MapperConfig``, ``threads=2``) over a drive's
scans, each mapper fresh: with distortion off, in this tree and in the ``mapping``
package of revision ``--mapper-against`` (run in a subprocess on the same inputs, rounds
alternating); with it on, each beam traced from its own origin and, for the cost of
that, from the sweep's end as before. This tree's three cases take each scan in turn.
"""

from __future__ import annotations

import argparse
import os
import pickle
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from offroad.sim.config import LidarConfig, WorldConfig
from offroad.sim.world import World

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_ground_truth import extract_package, load_revision  # noqa: E402


def main() -> None:
    from offroad.envs.maps import sweep_input

    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--against", default="7ca1f6f")
    parser.add_argument("--repeat", type=int, default=40)
    parser.add_argument("--mapper-against", default="555a002")
    parser.add_argument("--scans", type=int, default=40, help="drive scans per mapper run")
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--replay", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.replay:
        replay(args.replay)
        return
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
    print(f"\nsensor moved {moved:.3f} m over the sweep\n")
    bench_mapper(args.mapper_against, args.scans, args.rounds)


def drive_inputs(motion: bool, n: int) -> list[dict]:
    """The env's mapper inputs over ``n`` scans of a drive at 1 m/s turning at 1 rad/s
    (plain dicts of arrays, for another revision's Mapper too)."""
    from offroad.envs.maps import sweep_input

    world = World(WorldConfig(lidar=LidarConfig(motion_distortion=motion)))
    out = []
    for _ in range(n):
        world.step(1.0, 1.0)
        mi = sweep_input(world, world.scan(), world.robot_state())
        out.append(
            dict(
                points_world=mi.points_world,
                origin_world=mi.origin_world,
                labels=mi.labels,
                hit=mi.hit,
                robot_pose=mi.robot_pose,
                beam_origins_world=mi.beam_origins_world,
            )
        )
    return out


def _mapper():
    from offroad.mapping.config import MapperConfig
    from offroad.mapping.grid import GridSpec
    from offroad.mapping.mapper import Mapper

    return Mapper.from_config(MapperConfig(), GridSpec((-50.0, -50.0), 0.2, (500, 500)))


def _update(mapper, kw: dict, per_beam: bool) -> float:
    """One ``Mapper.update`` of the input ``kw``, seconds; ``per_beam``: pass the beam
    origins."""
    kw = dict(kw)
    origins = kw.pop("beam_origins_world")
    if per_beam:
        kw["beam_origins_world"] = origins
    t = time.perf_counter()
    mapper.update(**kw)
    return time.perf_counter() - t


def time_updates(inputs: list[dict], per_beam: bool, warmup: int = 3) -> list[float]:
    """``Mapper.update`` wall times (s) over ``inputs`` on a fresh default Mapper, after
    ``warmup`` scans; ``per_beam``: pass the beam origins."""
    mapper = _mapper()
    times = [_update(mapper, kw, per_beam) for kw in inputs]
    mapper.close()
    return times[warmup:]


def time_interleaved(cases: dict, warmup: int = 3) -> dict[str, list[float]]:
    """``Mapper.update`` wall times (s) per case ``name -> (inputs, per_beam)``, each on
    its own fresh Mapper, scan ``k`` of every case in turn (the order alternating), so
    that the machine's drift hits the cases alike."""
    mappers = {name: _mapper() for name in cases}
    names = list(cases)
    times = {name: [] for name in names}
    n = len(next(iter(cases.values()))[0])
    for k in range(n):
        for name in names if k % 2 else names[::-1]:
            inputs, per_beam = cases[name]
            dt = _update(mappers[name], inputs[k], per_beam)
            if k >= warmup:
                times[name].append(dt)
    for mapper in mappers.values():
        mapper.close()
    return times


def anchor_tree(rev: str, packages: tuple[str, ...] = ("mapping",)) -> str:
    """A folder holding revision ``rev``'s ``packages`` (top-level folders of the
    repository) as ``offroad.<name>``: first on ``PYTHONPATH``, they are imported instead
    of this tree's, and the other packages come from this tree."""
    root = Path(tempfile.mkdtemp())
    for package in packages:
        extract_package(rev, package, root / "offroad" / package)
    return str(root)


def bench_mapper(rev: str, n: int, rounds: int) -> None:
    off, on = drive_inputs(False, n), drive_inputs(True, n)
    tree = anchor_tree(rev)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "inputs.pkl"
        path.write_bytes(pickle.dumps(off))
        env = dict(os.environ, PYTHONPATH=tree + os.pathsep + os.environ.get("PYTHONPATH", ""))
        t = {"anchor off": [], "off": [], "on, per-beam origins": [], "on, one origin": []}
        for _ in range(rounds):
            out = subprocess.run(
                [sys.executable, __file__, "--replay", str(path)],
                env=env,
                capture_output=True,
                text=True,
                check=True,
            ).stdout
            where, times = out.split("\n", 1)
            assert where.startswith(tree), f"the anchor run imported {where}"
            t["anchor off"] += [float(v) for v in times.split()]
            cases = {
                "off": (off, False),
                "on, per-beam origins": (on, True),
                "on, one origin": (on, False),
            }
            for name, v in time_interleaved(cases).items():
                t[name] += v
    ms = {k: 1e3 * float(np.median(v)) for k, v in t.items()}
    print(f"| Mapper.update, {n} scans of a drive, {rounds} rounds | median [ms] |")
    print("|---|---|")
    print(f"| distortion off, mapping of {rev} (anchor) | {ms['anchor off']:.2f} |")
    print(f"| distortion off, this tree | {ms['off']:.2f} ({ms['off'] / ms['anchor off']:.2f}x) |")
    print(f"| distortion on, each beam from its own origin | {ms['on, per-beam origins']:.2f} |")
    print(f"| distortion on, every beam from the sweep's end | {ms['on, one origin']:.2f} |")


def replay(path: str) -> None:
    """``--replay``: time ``Mapper.update`` over pickled inputs with whatever
    ``offroad.mapping`` imports (another revision's, in :func:`bench_mapper`)."""
    import offroad.mapping

    inputs = pickle.loads(Path(path).read_bytes())
    print(offroad.mapping.__file__)
    print(" ".join(f"{v:.6f}" for v in time_updates(inputs, False)))


if __name__ == "__main__":
    main()
