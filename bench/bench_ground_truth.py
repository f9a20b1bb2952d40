"""Ground-truth ORAD-3D voxels per frame (``GroundTruth.orad_voxels``), against an
earlier revision of the same code, side by side in one run.

Run: ``python bench/bench_ground_truth.py [--against REV] [--seeds 1 2 3] [--poses 6]``
(prints Markdown; run it in a git checkout). For each default world (``WorldConfig(seed)``,
100 m, 260 object parts) both implementations voxelise the same random poses (inside
+-30 m, any yaw), alternating, and the table gives the mean time per frame and whether
the voxels are identical. ``--against`` names the revision whose ``sim/ground_truth.py``
is the anchor (default ``ede95c6``, before the speed-up).
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from offroad.sim.config import WorldConfig
from offroad.sim.world import World


def load_revision(rev: str, source: str = "sim/ground_truth.py"):
    """The module ``source`` (a path in the repository) as it was at git revision ``rev``,
    loaded under the name ``<stem>_anchor`` (its imports resolve to this tree)."""
    here = Path(__file__).resolve().parents[1]
    text = subprocess.run(
        ["git", "-C", str(here), "show", f"{rev}:{source}"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    name = f"{Path(source).stem}_anchor"
    path = Path(tempfile.mkdtemp()) / f"{name}.py"
    path.write_text(text)
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def extract_package(rev: str, package: str, dest: Path) -> None:
    """Write the folder ``package`` of git revision ``rev`` of this repository into
    ``dest`` (made if missing)."""
    here = Path(__file__).resolve().parents[1]
    dest.mkdir(parents=True, exist_ok=True)
    archive = subprocess.run(
        ["git", "-C", str(here), "archive", rev, package], capture_output=True, check=True
    ).stdout
    tar = ["tar", "-x", "--strip-components=1", "-C", str(dest)]
    subprocess.run(tar, input=archive, check=True)


def load_package(rev: str, package: str = "mapping"):
    """The top-level package ``package`` (a folder of the repository) as it was at git
    revision ``rev``, imported as ``offroad_<rev>.<package>`` beside this tree's: its own
    imports of ``offroad.<package>`` are renamed to match, so both run in one process
    (its layer registry, for one, is its own). Kept under ``~/.cache/offroad-bench`` so
    that numba compiles it once.

    Call it only in a process whose numba cache is not this tree's (``NUMBA_CACHE_DIR``
    set elsewhere): numba can type the two copies' records as one union, and this tree's
    cached kernels would then name ``offroad_<rev>``, which a later process cannot
    import."""
    if not os.environ.get("NUMBA_CACHE_DIR"):
        raise RuntimeError("load_package needs NUMBA_CACHE_DIR set to a cache of its own, got none")
    name = f"offroad_{rev}"
    root = Path.home() / ".cache" / "offroad-bench" / rev
    dest = root / name / package
    if not dest.is_dir():
        extract_package(rev, package, dest)
        (root / name / "__init__.py").write_text("")
        for path in dest.rglob("*.py"):
            text = path.read_text()
            path.write_text(text.replace(f"offroad.{package}", f"{name}.{package}"))
    if str(root) not in sys.path:
        sys.path.insert(0, str(root))
    return importlib.import_module(f"{name}.{package}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--against", default="ede95c6")
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    parser.add_argument("--poses", type=int, default=6)
    args = parser.parse_args()
    anchor = load_revision(args.against)
    print(f"| world seed | parts | {args.against} [ms] | this tree [ms] | speed-up | identical |")
    print("|---|---|---|---|---|---|")
    for seed in args.seeds:
        world = World(WorldConfig(seed=seed))
        now = world.ground_truth
        then = anchor.GroundTruth(world.terrain, now.parts)
        rng = np.random.default_rng(seed)
        poses = []
        for _ in range(args.poses):
            x, y = rng.uniform(-30.0, 30.0, 2)
            yaw = float(rng.uniform(-np.pi, np.pi))
            poses.append((x, y, float(world.terrain.height_at(x, y)), yaw))
        now.orad_voxels(poses[0])  # compile
        then.orad_voxels(poses[0])
        t_then = t_now = 0.0
        same = True
        for pose in poses:
            t = time.perf_counter()
            a = then.orad_voxels(pose)
            t_then += time.perf_counter() - t
            t = time.perf_counter()
            b = now.orad_voxels(pose)
            t_now += time.perf_counter() - t
            same &= bool(np.array_equal(a, b))
        a_ms, b_ms = t_then / len(poses) * 1e3, t_now / len(poses) * 1e3
        print(
            f"| {seed} | {len(now.parts)} | {a_ms:.1f} | {b_ms:.1f} | {a_ms / b_ms:.1f}x | "
            f"{same} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
