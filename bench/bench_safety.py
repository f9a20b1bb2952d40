"""Safety at drop-offs: the A* driver with and without the drop-off layer, side by side.

Run: ``python bench/bench_safety.py [--episodes N] [--seed S] [--backend ray|serial]
[--skip-episodes] [--skip-speed] [--out DIR]`` (prints Markdown). "Without" is the mapper with its
``dropoff`` section disabled (``{"dropoff": {"enabled": false}}``): traversability and the
driver then behave as before the layer existed (unseen cells behind an edge are cheap
unknown ground). Four parts, each measured in this run:

1. The drop-off scenarios (``pit``, ``plateau``, ``ramp_side_edge``, ``no_way_down``),
   each run with and without the layer: the verdict, the end cause and the peak tilt.
2. ``N`` default ``online`` episodes of the A* driver (seeds ``S .. S+N-1``, the default
   world generator), with and without the layer, on the experiment runner (Ray on
   127.0.0.1 by default): success, SPL, and the end causes (roll-overs, time-outs,
   no-paths, stuck), and the peak roll and pitch.
3. ``Mapper.update`` for VLP-16 scans (16 x 1800) of the default simulated world, the
   default ``MapperConfig`` (``threads=2``) with and without the layer, each scan fed to
   both mappers in turn, so that the machine's drift hits both alike.
4. ``online`` env steps/s (the env's default mapper, 360 columns) with and without the
   layer, interleaved rounds of the same action sequence.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")  # before Ray's import
os.environ.setdefault("MUJOCO_GL", "egl")

from offroad.envs.experiments import RunSpec, run_sweep  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_mapping import interleaved_updates, world_scans  # noqa: E402

WITHOUT = {"dropoff": {"enabled": False}}
SCENARIOS = ("pit", "plateau", "ramp_side_edge", "no_way_down")


def bench_scenarios() -> list[str]:
    from offroad.envs.scenario import load_scenario, run_scenario

    rows = [
        "### Drop-off scenarios, without and with the layer",
        "",
        "| scenario | layer | result | end | time [s] | path [m] | collisions | max tilt [deg] "
        "| verdict |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name in SCENARIOS:
        sc = load_scenario(name)
        for label, mapper in (("without", WITHOUT), ("with", {})):
            runs = [r.model_copy(update={"mapper": mapper}) for r in sc.runs]
            trace = run_scenario(sc.model_copy(update={"runs": runs}), 0)
            rows.append(
                f"| {name} | {label} | {'pass' if trace['passed'] else 'FAIL'} | "
                f"{trace['end_cause']} | {trace['time']:.1f} | {trace['path_length']:.1f} | "
                f"{trace['collisions']} | {trace['max_tilt_deg']:.1f} | {trace['verdict']} |"
            )
    return rows


def bench_episodes(n: int, seed: int, backend: str, out: str | None = None) -> list[str]:
    conditions = {"without": {"mapper_config": WITHOUT}, "with": {}}
    specs = {
        label: [RunSpec(seed=seed + k, driver="astar", mode="online", env=env) for k in range(n)]
        for label, env in conditions.items()
    }
    # compile the kernels once, so that no worker pays the first run's compile
    run_sweep(specs["with"][:1], tempfile.mkdtemp(), backend="serial")
    with tempfile.TemporaryDirectory() as scratch:
        t = time.perf_counter()
        rows = run_sweep(
            specs["without"] + specs["with"], out or scratch, backend=backend, timeout_s=1800
        )
        wall = time.perf_counter() - t
    by_label = {"without": rows[:n], "with": rows[n:]}
    lines = [
        f"### {n} default online episodes of the A* driver (seeds {seed}..{seed + n - 1}), "
        f"without and with the layer ({backend}, {wall:.0f} s)",
        "",
        "| layer | success | SPL | rolled_over | time_limit | no_path | stuck | failed runs "
        "| peak pitch p95 / max [deg] | peak roll p95 / max [deg] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for label, rs in by_label.items():
        ok = [r["metrics"] for r in rs if r["status"] == "ok"]
        causes = [m["end_cause"] for m in ok]
        pitch = np.array([m["max_pitch_deg"] for m in ok])
        roll = np.array([m["max_roll_deg"] for m in ok])
        lines.append(
            f"| {label} | {np.mean([m['success'] for m in ok]):.3f} | "
            f"{np.mean([m['spl'] for m in ok]):.3f} | "
            + " | ".join(
                str(causes.count(c)) for c in ("rolled_over", "time_limit", "no_path", "stuck")
            )
            + f" | {len(rs) - len(ok)} | {np.percentile(pitch, 95):.1f} / {pitch.max():.1f} | "
            f"{np.percentile(roll, 95):.1f} / {roll.max():.1f} |"
        )
    lost = [
        (a["spec"]["seed"], a["metrics"]["end_cause"], b["metrics"]["end_cause"])
        for a, b in zip(by_label["without"], by_label["with"], strict=True)
        if a["status"] == b["status"] == "ok"
        and a["metrics"]["end_cause"] != b["metrics"]["end_cause"]
    ]
    if lost:
        lines += [
            "",
            "Episodes that ended differently (seed: without -> with): "
            + ", ".join(f"{s}: {x} -> {y}" for s, x, y in lost),
        ]
    for label, rs in by_label.items():
        failed = [
            f"{r['spec']['seed']} ({r['metrics'].get('end_cause', r['status'])})"
            for r in rs
            if not r["metrics"].get("success")
        ]
        lines += ["", f"Not reached {label} the layer: {', '.join(failed) or 'none'}"]
    return lines


def bench_mapper_speed(n_scans: int) -> list[str]:
    from offroad.mapping.config import MapperConfig

    configs = {"without": MapperConfig.model_validate(WITHOUT), "with": MapperConfig()}
    totals, stages = interleaved_updates(configs, world_scans, n_scans, "dropoff")
    layer = stages["with"]
    rows = [
        f"### Mapper.update, VLP-16 scans (16 x 1800) of the default world, threads=2, "
        f"{n_scans} scans (each to both mappers in turn)",
        "",
        "| layer | total median (ms) | total mean (ms) |",
        "|---|---|---|",
    ]
    for name, v in totals.items():
        a = 1e3 * np.asarray(v)
        rows.append(f"| {name} | {np.median(a):.2f} | {a.mean():.2f} |")
    d = 1e3 * (np.asarray(totals["with"]) - np.asarray(totals["without"]))
    rows.append(f"| with − without, per scan | {np.median(d):+.2f} | {d.mean():+.2f} |")
    rows.append(f"\nThe dropoff layer's own time: median {1e3 * np.median(layer):.2f} ms.")
    return rows


def bench_env_speed(steps: int, rounds: int) -> list[str]:
    from offroad.envs.offroad_nav import OffRoadNavEnv

    actions = np.random.default_rng(0).uniform(-1, 1, (steps, 2)).astype(np.float32)
    actions[:, 0] = np.abs(actions[:, 0])  # mostly forward, so the maps keep changing
    rates: dict[str, list[float]] = {"without": [], "with": []}
    envs = {
        "without": OffRoadNavEnv(mapper_config=WITHOUT),
        "with": OffRoadNavEnv(),
    }
    for r in range(rounds + 1):  # the first round warms up
        for name in list(envs) if r % 2 else list(envs)[::-1]:
            env = envs[name]
            env.reset(seed=5)
            t = time.perf_counter()
            for a in actions:
                _, _, term, trunc, _ = env.step(a)
                if term or trunc:
                    env.reset(seed=5)
            if r > 0:
                rates[name].append(steps / (time.perf_counter() - t))
    for env in envs.values():
        env.close()
    rows = [
        f"### online env steps/s, {rounds} interleaved rounds of {steps} steps",
        "",
        "| layer | steps/s median | range |",
        "|---|---|---|",
    ]
    for name, v in rates.items():
        rows.append(f"| {name} | {np.median(v):.1f} | {min(v):.1f}–{max(v):.1f} |")
    ratio = np.median(rates["with"]) / np.median(rates["without"])
    rows.append(f"\nwith / without: {ratio:.3f} ({100 * (ratio - 1):+.1f} %)")
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--seed", type=int, default=1000, help="first episode seed")
    parser.add_argument("--backend", choices=["ray", "serial"], default="ray")
    parser.add_argument("--scans", type=int, default=100)
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--rounds", type=int, default=4)
    parser.add_argument("--skip-scenarios", action="store_true")
    parser.add_argument("--skip-episodes", action="store_true")
    parser.add_argument("--skip-speed", action="store_true")
    parser.add_argument("--out", help="keep the episode sweep here (results.jsonl; resumable)")
    args = parser.parse_args()
    parts = []
    if not args.skip_scenarios:
        parts.append(bench_scenarios())
    if not args.skip_speed:
        parts.append(bench_mapper_speed(args.scans))
        parts.append(bench_env_speed(args.steps, args.rounds))
    if not args.skip_episodes:
        parts.append(bench_episodes(args.episodes, args.seed, args.backend, args.out))
    for rows in parts:
        print("\n".join(rows) + "\n", flush=True)


if __name__ == "__main__":
    main()
