"""What the first run compiles, kernel by kernel, and what the cold ``offroad demo`` costs.

Run: ``python bench/bench_compile.py`` (about 4 minutes). Each measurement is a fresh
process with an empty ``NUMBA_CACHE_DIR``, so numba compiles every kernel it meets, as on
a fresh install.

1. The README's first command, ``offroad demo --seed 0``: cold with its compile helper
   (:mod:`offroad.envs.warmup`, the default), cold without it
   (``OFFROAD_PARALLEL_COMPILE=0``), and warm (reusing the first run's cache): wall time
   of the whole command.
2. The same episode in one process, without the helper, with numba's compile events
   recorded: per kernel, the compile time excluding the kernels it compiled inside it,
   and how many specialisations (argument-type signatures) it holds at the end. A kernel
   with more than one is compiled once per caller's dtypes.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

PROBE = r"""
import json, sys, threading, time
from collections import defaultdict
import numba.core.event as ev

totals = defaultdict(float)
dispatchers = {}
stack = []
lock = threading.Lock()

class Exclusive(ev.Listener):
    def on_start(self, event):
        with lock:
            stack.append([event.data["dispatcher"], time.perf_counter(), 0.0])

    def on_end(self, event):
        with lock:
            disp, t0, inner = stack.pop()
            took = time.perf_counter() - t0
            name = f"{disp.py_func.__module__}.{disp.py_func.__qualname__}"
            totals[name] += took - inner
            dispatchers[name] = disp
            if stack:
                stack[-1][2] += took

ev.register("numba:compile", Exclusive())
t0 = time.perf_counter()
from offroad.envs.demo import run_demo
run_demo(seed=0, out=sys.argv[1], third_person=False, log=lambda s: None)
wall = time.perf_counter() - t0
sigs = {name: len(d.signatures) for name, d in dispatchers.items()}
print(json.dumps({"wall": wall, "totals": totals, "sigs": sigs}))
"""


def _cold_cli(cache: str, out: str, helper: bool = True) -> float:
    env = {**os.environ, "NUMBA_CACHE_DIR": cache, "MUJOCO_GL": "egl"}
    env["OFFROAD_PARALLEL_COMPILE"] = "1" if helper else "0"
    t = time.perf_counter()
    subprocess.run(
        ["offroad", "demo", "--seed", "0", "--out", out],
        env=env,
        check=True,
        capture_output=True,
    )
    return time.perf_counter() - t


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--top", type=int, default=25, help="kernels listed")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        cache = os.path.join(tmp, "cache")
        cold = _cold_cli(cache, os.path.join(tmp, "a"))
        warm = _cold_cli(cache, os.path.join(tmp, "b"))
        alone = _cold_cli(os.path.join(tmp, "cache1"), os.path.join(tmp, "c"), helper=False)
        print("| `offroad demo --seed 0` | wall [s] |")
        print("|---|---|")
        print(f"| cold (empty numba cache), compile helper on (default) | {cold:.1f} |")
        print(f"| cold, compile helper off (`OFFROAD_PARALLEL_COMPILE=0`) | {alone:.1f} |")
        print(f"| warm (cached) | {warm:.1f} |")
        print()
        env = {
            **os.environ,
            "NUMBA_CACHE_DIR": os.path.join(tmp, "cache2"),
            "MUJOCO_GL": "egl",
            "OFFROAD_PARALLEL_COMPILE": "0",
        }
        out = subprocess.run(
            [sys.executable, "-c", PROBE, os.path.join(tmp, "d")],
            env=env,
            check=True,
            capture_output=True,
            text=True,
        )
    r = json.loads(out.stdout.strip().splitlines()[-1])
    rows = sorted(r["totals"].items(), key=lambda kv: -kv[1])
    total = sum(v for _, v in rows)
    print(
        f"Cold demo episode without rendering: {r['wall']:.1f} s wall, {total:.1f} s compiling "
        f"{len(rows)} kernels ({sum(r['sigs'].values())} specialisations)."
    )
    print()
    print("| kernel | compile [s] (exclusive) | specialisations |")
    print("|---|---|---|")
    for name, sec in rows[: args.top]:
        print(f"| `{name.removeprefix('offroad.')}` | {sec:.2f} | {r['sigs'][name]} |")
    rest = rows[args.top :]
    if rest:
        print(f"| {len(rest)} others | {sum(v for _, v in rest):.2f} | |")


if __name__ == "__main__":
    main()
