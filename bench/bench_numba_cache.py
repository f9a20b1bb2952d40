"""Cold vs warm numba cache: a fresh process's first scan and first map update.

Run: ``python bench/bench_numba_cache.py``. Each row is a new Python process; the cold one
gets an empty ``NUMBA_CACHE_DIR``, the warm ones reuse what the cold one wrote.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile

PROBE = r"""
import json, time
t = time.perf_counter()
from offroad.sim.world import World
from offroad.mapping.mapper import Mapper
from offroad.mapping.config import MapperConfig
from offroad.mapping.grid import GridSpec
from offroad.envs.observations import EgoGridObservation
t_import = time.perf_counter() - t
from offroad.envs.offroad_nav import default_env_world
world = World(default_env_world())
t = time.perf_counter(); scan = world.scan(); t_scan = time.perf_counter() - t
t = time.perf_counter(); scan2 = world.scan(); t_scan2 = time.perf_counter() - t
grid = GridSpec((-50.0, -50.0), 0.2, (500, 500))
mapper = Mapper.from_config(MapperConfig(), grid2d=grid)
pts, hit = scan.beam_endpoints_world()
state = world.robot_state()
t = time.perf_counter()
mapper.update(pts, scan.origin_world, labels=scan.labels.ravel(), hit=hit, robot_pose=state.pose)
t_map = time.perf_counter() - t
t = time.perf_counter()
mapper.update(pts, scan.origin_world, labels=scan.labels.ravel(), hit=hit, robot_pose=state.pose)
t_map2 = time.perf_counter() - t
print(json.dumps(dict(imports=t_import, first_scan=t_scan, second_scan=t_scan2,
                      first_update=t_map, second_update=t_map2)))
"""


def run(cache_dir: str) -> dict:
    env = {**os.environ, "NUMBA_CACHE_DIR": cache_dir}
    out = subprocess.run(
        [sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, check=True
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    with tempfile.TemporaryDirectory() as cache:
        rows = [("cold (empty cache)", run(cache)), ("warm", run(cache)), ("warm", run(cache))]
    print(
        "| process | imports [s] | first scan [ms] | 2nd scan [ms] | first map update [ms] |"
        " 2nd update [ms] |"
    )
    print("|---|---|---|---|---|---|")
    for name, r in rows:
        print(
            f"| {name} | {r['imports']:.2f} | {r['first_scan'] * 1e3:.0f} | "
            f"{r['second_scan'] * 1e3:.1f} | {r['first_update'] * 1e3:.0f} | "
            f"{r['second_update'] * 1e3:.1f} |"
        )


if __name__ == "__main__":
    main()
