"""Sweep throughput on Ray: 1 worker against 2, and Ray's overhead against the serial
backend, on the same runs.

Run: ``python bench/bench_sweep.py [--episodes N] [--seed S]`` (prints Markdown). The
sweep is ``N`` default ``online`` episodes of the A* driver (seeds ``S .. S+N-1``). It
runs three times into fresh folders: the serial backend (in this process), a local Ray
with 1 CPU, and a local Ray with 2 CPUs (both bound to 127.0.0.1). Every backend must
give identical metrics; throughput is runs per minute of wall time, and Ray's overhead
per run is (Ray with 1 worker - serial) / N.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")  # before Ray's import

from offroad.envs.experiments import RunSpec, run_sweep  # noqa: E402


def timed(specs, backend: str, num_cpus: int | None) -> tuple[float, list[dict]]:
    import ray

    with tempfile.TemporaryDirectory() as out:
        t = time.perf_counter()
        rows = run_sweep(specs, out, backend=backend, num_cpus=num_cpus, timeout_s=1800)
        wall = time.perf_counter() - t
    if ray.is_initialized():
        ray.shutdown()
    return wall, rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--episodes", type=int, default=40)
    parser.add_argument("--seed", type=int, default=700, help="first episode seed")
    args = parser.parse_args()
    specs = [
        RunSpec(seed=args.seed + k, driver="astar", mode="online") for k in range(args.episodes)
    ]
    # compile the kernels once, so that no backend pays the first run's compile
    run_sweep(specs[:1], tempfile.mkdtemp(), backend="serial")
    results = {
        "serial (this process)": timed(specs, "serial", None),
        "Ray, 1 worker": timed(specs, "ray", 1),
        "Ray, 2 workers": timed(specs, "ray", 2),
    }
    reference = [r["metrics"] for r in results["serial (this process)"][1]]
    n = len(specs)
    print(f"### Sweep of {n} default online A* episodes (seeds {args.seed}..{args.seed + n - 1})\n")
    print("| backend | wall (s) | runs/min | x 1 worker | failed | metrics as serial |")
    print("|---|---|---|---|---|---|")
    one = results["Ray, 1 worker"][0]
    for name, (wall, rows) in results.items():
        same = [r["metrics"] for r in rows] == reference
        failed = sum(r["status"] != "ok" for r in rows)
        print(
            f"| {name} | {wall:.1f} | {60 * n / wall:.1f} | {one / wall:.2f} | {failed} | "
            f"{'identical' if same else 'DIFFERENT'} |"
        )
    serial = results["serial (this process)"][0]
    print(f"\nRay's overhead per run (1 worker - serial): {1e3 * (one - serial) / n:+.0f} ms")
    success = sum(bool(m.get("success")) for m in reference) / n
    print(f"A* success over the sweep: {success:.2f}")


if __name__ == "__main__":
    main()
