"""The offroad command line: demo, run, sweep, train, eval, scenario, snapshot, map and
dataset.

``offroad --help`` lists the commands and ``offroad COMMAND --help`` their options (every
option says its default).
"""

from __future__ import annotations

import argparse
import os
import sys


def _cmd_snapshot(args: argparse.Namespace) -> int:
    from offroad.envs.snapshot import snapshot
    from offroad.sim.config import WorldConfig

    config = WorldConfig.from_yaml(args.config) if args.config else None
    steps = snapshot(args.seed, args.out, config=config, render=not args.no_render)
    width = max(len(name) for name, _, _ in steps)
    for name, seconds, detail in steps:
        print(f"{name:<{width}}  {seconds * 1e3:9.1f} ms  {detail}")
    return 0


def _env_kwargs(args: argparse.Namespace) -> dict:
    from offroad.sim.config import WorldConfig

    kw: dict = {"observation_mode": args.mode or "online"}
    if getattr(args, "config", None):
        kw["world_config"] = WorldConfig.from_yaml(args.config)
    if getattr(args, "goal_distance", None):
        kw["goal_distance"] = tuple(args.goal_distance)
    return kw


def _record_target(option: str, target: str | None, suffix: str, out: str, episodes: int):
    """A recording target: ``""`` (the option alone) is ``out``, a file must end in
    ``suffix`` and needs one episode."""
    if target is None:
        return None
    if target == "":
        return out
    if not target.endswith(suffix):
        raise ValueError(f"{option} {target}: a file to record into must end in {suffix}")
    if episodes != 1:
        raise ValueError(
            f"{option} {target} names one file, but {episodes} episodes run; give {option} "
            "alone to write one file per episode into --out"
        )
    return target


def _record_options(args: argparse.Namespace, episodes: int, in_process: bool = True):
    """``--record``, ``--rrd`` and ``--viewer`` as
    :class:`~offroad.envs.recording.RecordOptions`, or None when none is given."""
    record, rrd = getattr(args, "record", None), getattr(args, "rrd", None)
    viewer = getattr(args, "viewer", None) == "rerun"
    if record is None and rrd is None and not viewer:
        return None
    from offroad.envs.recording import RecordOptions, check_ros_extra

    if record is not None:
        check_ros_extra()  # a missing extra fails before any run
    if rrd is not None or viewer:
        from offroad.envs.viewer import check_rerun

        check_rerun()
    if viewer and not in_process:
        raise ValueError("--viewer rerun streams from this process: use --backend serial")
    return RecordOptions(
        mcap=_record_target("--record", record, ".mcap", args.out, episodes),
        rrd=_record_target("--rrd", rrd, ".rrd", args.out, episodes),
        viewer=viewer,
        map_rate_hz=args.record_map_hz,
    )


def _cmd_demo(args: argparse.Namespace) -> int:
    from offroad.envs.demo import run_demo

    run_demo(
        seed=args.seed,
        out=args.out,
        max_steps=args.max_steps,
        env_kwargs=_env_kwargs(args),
        third_person=not args.no_render,
        logs=_record_options(args, 1),
    )
    return 0


def _write_table(rows: list[dict], out: str, title: str) -> str:
    """Markdown summary + per-episode CSV; returns the Markdown."""
    import csv
    import io
    from pathlib import Path

    from offroad.mapping.atomic import atomic_write_bytes

    n = len(rows)
    mean = lambda k: sum(float(r[k]) for r in rows) / max(n, 1)  # noqa: E731
    md = [
        f"## {title}",
        "",
        "| episodes | success | SPL | time [s] | collisions | path [m] |",
        "|---|---|---|---|---|---|",
        f"| {n} | {mean('success'):.2f} | {mean('spl'):.2f} | {mean('time'):.1f} | "
        f"{mean('collisions'):.1f} | {mean('path_length'):.1f} |",
        "",
        "| episode | seed | success | SPL | time [s] | collisions | path [m] | status | end |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        md.append(
            f"| {r['episode']} | {r['seed']} | {r['success']} | {r['spl']:.2f} | "
            f"{r['time']:.1f} | {r['collisions']} | {r['path_length']:.1f} | "
            f"{r['status']} | {r['end_cause']} |"
        )
    text = "\n".join(md) + "\n"
    buf = io.StringIO()
    if rows:
        writer = csv.DictWriter(buf, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    atomic_write_bytes(Path(out) / "metrics.md", text.encode())
    atomic_write_bytes(Path(out) / "metrics.csv", buf.getvalue().encode())
    return text


def _episode_specs(args: argparse.Namespace) -> list:
    """The runs of ``offroad run``: one per episode, seeds ``seed .. seed + N - 1``."""
    from offroad.envs.experiments import RunSpec
    from offroad.sim.config import WorldConfig

    world = WorldConfig.from_yaml(args.config).model_dump(mode="json") if args.config else {}
    env = {"goal_distance": list(args.goal_distance)} if args.goal_distance else {}
    trained = _policy_settings(args)
    if trained is not None:  # the env the policy was trained for, unless overridden
        world = world or dict(trained.world)
        if not args.goal_distance and trained.goal_distance:
            env["goal_distance"] = list(trained.goal_distance)
        if trained.max_episode_steps:
            env["max_episode_steps"] = trained.max_episode_steps
    mode = args.mode or "online"
    return [
        RunSpec(seed=args.seed + k, driver=args.driver, mode=mode, world=world, env=env)
        for k in range(args.episodes)
    ]


def _policy_settings(args: argparse.Namespace):
    """The settings a ``ppo:PATH`` driver's model was trained for (None for another driver
    or a model without them); sets ``args.mode`` to its mode where none is given, and
    refuses another mode (it changes the observation space). ``ppo`` alone becomes
    ``ppo:PATH`` of the policy shipped for ``args.mode`` (the default one if None)."""
    if args.driver == "ppo":
        from offroad.envs.policy_io import shipped_policy

        args.driver = f"ppo:{shipped_policy(args.mode)}"
    if not args.driver.startswith("ppo:"):
        return None
    from offroad.envs.policy_io import read_policy_settings

    path = args.driver[4:]
    trained = read_policy_settings(path)
    if trained is None:
        return None
    if args.mode is None:
        args.mode = trained.observation_mode
    elif args.mode != trained.observation_mode:
        raise ValueError(
            f"--mode {args.mode}: {path} was trained in {trained.observation_mode} mode, and "
            f"the mode fixes the observation space; run it with --mode {trained.observation_mode}"
        )
    return trained


def _cmd_run(args: argparse.Namespace) -> int:
    from offroad.envs.drivers import check_driver_name
    from offroad.envs.experiments import run_sweep, write_reports

    check_driver_name(args.driver)  # a bad name fails before any run
    rows = run_sweep(
        _episode_specs(args),
        args.out,
        backend=args.backend,
        num_cpus=args.jobs,
        address=args.address,
        progress=True,
        record=_record_options(args, args.episodes, in_process=args.backend == "serial"),
    )
    failed = [r for r in rows if r["status"] != "ok"]
    if failed:
        raise RuntimeError(f"run {failed[0]['spec']['seed']} failed: {failed[0]['error']}")
    table = [{"episode": k, **r["metrics"]} for k, r in enumerate(rows)]
    mode = args.mode or "online"
    print(_write_table(table, args.out, f"{args.driver} on OffRoadNav-v0 ({mode})"))
    write_reports(rows, args.out)
    print(f"wrote {args.out}/metrics.md, metrics.csv and results.jsonl")
    return 0


def _cmd_map(args: argparse.Namespace) -> int:
    from offroad.envs.recording import check_ros_extra

    check_ros_extra()
    from offroad.envs.replay import ReplayOptions, replay_log, write_outputs

    config = None
    if args.mapper_config:
        from offroad.mapping.config import MapperConfig

        config = MapperConfig.from_yaml(args.mapper_config)
    options = ReplayOptions(
        cloud_topic=args.cloud_topic,
        odom_topic=args.odom_topic,
        use_tf=args.tf,
        base_frame=args.base_frame,
        fixed_frame=args.fixed_frame,
        mapper_config=config,
        voxels=args.voxels,
        resolution=args.resolution,
        size=args.size,
        max_pose_gap=args.max_pose_gap,
        use_pattern=not args.drop_no_returns,
    )
    from tqdm import tqdm

    bars = []  # made at the first cloud: a log that fails its checks shows none

    def progress(read: int, total: int) -> None:
        if not bars:
            bars.append(tqdm(total=total, unit="cloud", desc="map"))
        bars[0].update(read - bars[0].n)

    try:
        replay = replay_log(args.log, options, progress=progress)
    finally:
        for bar in bars:
            bar.close()
    s = replay.summary
    print(
        f"{s.log}: fused {s.clouds_fused} of {s.clouds_read} clouds from {s.cloud_topic} "
        f"(frame {s.cloud_frame or '-'}), poses from {s.pose_source}; {s.points_in} returns, "
        f"{s.no_returns_placed} no-returns at max range, {s.nonfinite_dropped} non-finite "
        f"dropped, {s.skipped_no_pose} clouds without a pose; {s.wall_time_s:.1f} s"
    )
    for path in write_outputs(replay, args.out):
        print(f"wrote {path}")
    if s.partial:
        print(
            f"offroad: error: {s.log}: the log ends early or is corrupt ({s.error}); the maps "
            f"of the {s.clouds_fused} clouds read are written, marked partial",
            file=sys.stderr,
        )
        return 2
    if not s.clouds_fused:
        print(f"offroad: error: {s.log}: no cloud had a pose: nothing was mapped", file=sys.stderr)
        return 2
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from offroad.envs.experiments import SweepConfig, run_sweep, write_reports

    sweep = SweepConfig.from_yaml(args.sweep)
    rows = run_sweep(
        sweep.specs(),
        args.out,
        backend=args.backend,
        timeout_s=sweep.timeout_s,
        address=args.address,
        num_cpus=args.num_cpus,
        progress=True,
    )
    paths = write_reports(rows, args.out)
    print(paths["aggregates.md"].read_text())
    failed = sum(r["status"] != "ok" for r in rows)
    print(
        f"{len(rows)} runs ({failed} failed); wrote {args.out}/results.jsonl, "
        + ", ".join(p.name for p in paths.values())
    )
    return 0


def _cmd_dataset(args: argparse.Namespace) -> int:
    from offroad.envs.dataset_gen import generate_dataset

    config = _dataset_config(args.config) if args.config else None
    result = generate_dataset(
        args.out,
        args.frames,
        config,
        backend=args.backend,
        address=args.address,
        num_cpus=args.num_cpus,
        progress=True,
    )
    n = len(result["sequences"])
    print(
        f"{result['frames']} frames in {n - result['failed']} of {n} sequences; "
        f"card: {result['card']}"
    )
    return 1 if result["failed"] else 0


def _cmd_train(args: argparse.Namespace) -> int:
    from offroad.envs.hparams import PPOHyperparams
    from offroad.envs.train import train_ppo

    if args.algo != "ppo":
        raise ValueError(f"--algo {args.algo!r}: only 'ppo' is supported")
    hp = PPOHyperparams.from_yaml(args.hparams) if args.hparams else PPOHyperparams()
    given = {
        "timesteps": args.timesteps,
        "n_envs": args.n_envs,
        "checkpoint_every": args.checkpoint_every,
        "eval_every": args.eval_every,
        "eval_episodes": args.eval_episodes,
    }
    overrides = {k: v for k, v in given.items() if v is not None}
    if args.no_curriculum:
        overrides["curriculum"] = False
    hp = PPOHyperparams.from_mapping({**hp.model_dump(), **overrides}, "offroad train")
    train_ppo(out=args.out, hparams=hp, env_kwargs=_env_kwargs(args), seed=args.seed)
    print(
        f"wrote {args.out}/model.zip, best_model.zip, policy.zip (the best model, small, "
        "for driving), eval.csv and checkpoints/"
    )
    print(f"learning curve: {args.out}/learning_curve.png")
    return 0


def _cmd_eval(args: argparse.Namespace) -> int:
    from pathlib import Path

    from offroad.envs.policy_io import read_model_data

    if args.model is None:
        from offroad.envs.policy_io import shipped_policy

        args.model = str(shipped_policy(args.mode))
    read_model_data(Path(args.model))  # a missing or malformed file fails before any run
    args.driver = f"ppo:{args.model}"
    return _cmd_run(args)


def _picked_runs(sc, driver) -> list[int]:
    """The indices of the scenario's runs with this driver (every run for None)."""
    picked = [i for i, r in enumerate(sc.runs) if driver in (None, r.driver.name)]
    if not picked and driver is not None:
        known = sorted({r.driver.name for r in sc.runs})
        raise ValueError(f"scenario {sc.name!r} has no run with driver {driver!r} ({known})")
    return picked


def _scenario_specs(names, driver):
    from offroad.envs.experiments import RunSpec
    from offroad.envs.scenario import load_scenario

    specs = []
    for name in names:
        sc = load_scenario(name)
        specs += [
            RunSpec(kind="scenario", scenario=sc.name, run=i, driver=sc.runs[i].driver.name)
            for i in _picked_runs(sc, driver)
        ]
    return specs


def _cmd_scenario(args: argparse.Namespace) -> int:
    from offroad.envs.scenario import list_scenarios, load_scenario, results_table

    if args.action == "list":
        for name in list_scenarios():
            sc = load_scenario(name)
            drivers = ", ".join(r.driver.name for r in sc.runs)
            print(f"{name:<16} [{drivers}] {sc.description}")
        return 0
    if args.action == "run":
        if not args.name:
            raise ValueError("offroad scenario run needs a scenario NAME")
        from offroad.envs.scenario import run_scenario

        sc = load_scenario(args.name)
        picked = _picked_runs(sc, args.driver)
        logs = _record_options(args, len(picked))
        traces = [run_scenario(sc, i, out=args.out, record=True, logs=logs) for i in picked]
        for t in traces:
            for path in t.get("recordings", []):
                print(f"wrote {path}")
    else:
        from offroad.envs.experiments import run_sweep

        specs = _scenario_specs(list_scenarios(), args.driver)
        rows = run_sweep(
            specs,
            args.out,
            backend="ray" if args.jobs > 1 else "serial",
            num_cpus=args.jobs,
            progress=True,
            record=_record_options(args, len(specs), in_process=args.jobs <= 1),
        )
        traces = []
        for r in rows:
            if r["status"] != "ok":
                raise RuntimeError(f"scenario {r['spec']['scenario']} failed: {r['error']}")
            traces.append(
                {"scenario": r["spec"]["scenario"], "driver": r["spec"]["driver"], **r["metrics"]}
            )
    table = results_table(traces)
    print(table)
    if args.out:
        from pathlib import Path

        from offroad.mapping.atomic import atomic_write_bytes

        atomic_write_bytes(Path(args.out) / "results.md", table.encode())
    return 0 if all(t["passed"] for t in traces) else 1


DESCRIPTION = """\
Off-road navigation testbed. Every simulation command runs on a seeded world (the same
seed gives the same world and the same result); --config WORLD.yaml changes the world
(an example ships as offroad/assets/world.yaml). map replays a robot's own log (a ROS 1
or ROS 2 bag) through the same mapper; dataset writes labelled LiDAR frames with
ORAD-3D voxels from closed-loop drives.

The first run compiles the numba kernels once (cached afterwards) and says so."""

DRIVERS_HELP = (
    "astar (A* on the traversability costmap), astar-occupancy (A* on occupancy alone: "
    "every occupied cell is an obstacle, slopes are invisible), random, ppo (the PPO "
    "policy shipped with the package for --mode, ground_truth when none is given, or "
    "online; it sets the world, goal range and episode length it was trained for) or "
    "ppo:PATH (a saved stable-baselines3 PPO model)"
)


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows each option's default, except for flags and options without one."""

    def _get_help_string(self, action):
        if action.default is None or action.default is False:
            return action.help
        return super()._get_help_string(action)


def _int_at_least(lo: int):
    """An argparse type: a whole number ``>= lo``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a whole number, got {text!r}") from None
        if value < lo:
            raise argparse.ArgumentTypeError(f"must be >= {lo}, got {value}")
        return value

    return parse


_count = _int_at_least(1)
_seed = _int_at_least(0)


def _positive_float(text: str) -> float:
    """An argparse type: a finite number > 0."""
    import math

    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    fmt = _HelpFormatter
    parser = argparse.ArgumentParser(prog="offroad", description=DESCRIPTION, formatter_class=fmt)
    parser.add_argument("--debug", action="store_true", help="show the traceback of an error")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def command(name: str, help: str):
        p = sub.add_parser(name, help=help, description=help, formatter_class=fmt)
        p.add_argument(
            "--debug",
            action="store_true",
            default=argparse.SUPPRESS,
            help="show the traceback of an error",
        )
        return p

    def world_args(p, out_default: str, seed_help: str) -> None:
        p.add_argument("--seed", type=_seed, default=0, help=seed_help)
        p.add_argument("--out", default=out_default, help="output folder")
        p.add_argument(
            "--config",
            metavar="WORLD.yaml",
            help="world config file (terrain, objects, LiDAR, mission); default: the "
            "built-in 100 m world",
        )

    def env_args(p, out_default: str) -> None:
        world_args(p, out_default, "seed of the first episode (episode k uses seed + k)")
        p.add_argument(
            "--mode",
            choices=["online", "ground_truth", "lidar"],
            help="observation mode: maps built online from the LiDAR, privileged "
            "ground-truth maps, or raw LiDAR ranges (default: online, or the mode a "
            "trained policy was trained in)",
        )
        p.add_argument(
            "--goal-distance",
            type=float,
            nargs=2,
            metavar=("MIN", "MAX"),
            help="range of start-to-goal distances to sample, metres (default: 0.3 and "
            "0.6 times the terrain size, 30 60 on the default 100 m world)",
        )

    def runner_args(p, default_backend: str) -> None:
        p.add_argument(
            "--backend",
            default=default_backend,
            choices=["auto", "ray", "serial"],
            help="where the runs execute: Ray tasks, or one after the other in this process "
            "(auto: Ray where installed)",
        )
        p.add_argument(
            "--address",
            help="Ray cluster address (default: RAY_ADDRESS, else a local Ray on this machine)",
        )

    def record_args(p, named: str) -> None:
        p.add_argument(
            "--record",
            nargs="?",
            const="",
            metavar="FILE.mcap",
            help=f"also write each episode as a ROS 2 bag (MCAP: /points, /tf, /odom, /map, "
            f"/costmap, /plan, /goal_pose, /cmd_vel), {named} in --out; FILE.mcap names the "
            "file where one episode runs",
        )
        p.add_argument(
            "--rrd",
            nargs="?",
            const="",
            metavar="FILE.rrd",
            help=f"also save each episode as a rerun recording (robot, trajectory, scan, "
            f"voxels, maps, plan, goal on sim time), {named.replace('.mcap', '.rrd')} in "
            "--out; FILE.rrd names the file where one episode runs; open it with: rerun FILE",
        )
        p.add_argument(
            "--viewer",
            choices=["rerun"],
            help="stream each episode live to a rerun viewer spawned on this machine "
            "(needs a display)",
        )
        p.add_argument(
            "--record-map-hz",
            type=_positive_float,
            default=1.0,
            metavar="HZ",
            help="rate of the recorded maps (/map, /costmap, rerun map images and voxels)",
        )

    snap = command("snapshot", "build a world, scan once, write images and the scan")
    world_args(snap, "out/snapshot", "world seed")
    snap.add_argument("--no-render", action="store_true", help="skip the MuJoCo render")
    snap.set_defaults(func=_cmd_snapshot)

    demo = command("demo", "one closed-loop A* episode: GIF, map PNGs, metrics.json")
    env_args(demo, "out/demo")
    demo.add_argument("--max-steps", type=_count, default=1500, help="step budget (0.1 s each)")
    demo.add_argument("--no-render", action="store_true", help="skip the third-person view")
    record_args(demo, "SEED.mcap")
    demo.set_defaults(func=_cmd_demo)

    run = command("run", "run a driver for N episodes, write a metrics table (MD and CSV)")
    env_args(run, "out/run")
    run.add_argument("--driver", default="astar", help=DRIVERS_HELP)
    run.add_argument("--episodes", type=_count, default=5, help="number of episodes")
    runner_args(run, default_backend="serial")
    run.add_argument("--jobs", type=_count, default=None, help="CPUs of a local Ray (ray backend)")
    record_args(run, "SEED.mcap")
    run.set_defaults(func=_cmd_run)

    mp = command("map", "replay a robot log (ROS 2 MCAP or sqlite3, ROS 1 bag) through the mapper")
    mp.add_argument("log", metavar="LOG", help="a .mcap file, a rosbag2 folder or a ROS 1 .bag")
    mp.add_argument(
        "--cloud-topic", default="/points", help="sensor_msgs/PointCloud2 topic of the LiDAR"
    )
    pose = mp.add_mutually_exclusive_group()
    pose.add_argument(
        "--odom-topic",
        help="nav_msgs/Odometry topic of the base pose (default: /odom where the log has it, "
        "else TF)",
    )
    pose.add_argument(
        "--tf", action="store_true", help="take the base pose from /tf (fixed frame to base)"
    )
    mp.add_argument(
        "--base-frame",
        help="the robot's base frame (default: the odometry's child frame, else base_link)",
    )
    mp.add_argument(
        "--fixed-frame", help="map frame of the TF chain (default: the root of the base frame)"
    )
    mp.add_argument("--out", default="out/map", help="output folder (PNGs, PGM+YAML, npz, JSON)")
    mp.add_argument(
        "--mapper-config",
        metavar="MAPPER.yaml",
        help="mapper config file (default: the recorded episode's, else the env's 2D layers)",
    )
    mp.add_argument(
        "--voxels", action="store_true", help="also build the 3D voxels and write ORAD-3D voxels"
    )
    mp.add_argument(
        "--resolution",
        type=_positive_float,
        help="map cell size, metres (default: the recorded grid, else 0.2)",
    )
    mp.add_argument(
        "--size",
        type=_positive_float,
        help="edge of the square map around the first pose, metres (default: the recorded "
        "grid, else 100)",
    )
    mp.add_argument(
        "--max-pose-gap",
        type=_positive_float,
        default=0.5,
        metavar="S",
        help="longest gap between two pose samples to interpolate across, seconds (a cloud "
        "with no pose is skipped and counted)",
    )
    mp.add_argument(
        "--drop-no-returns",
        action="store_true",
        help="drop beams without a return even where the log has the beam pattern (default: "
        "they clear space up to max range, as online)",
    )
    mp.set_defaults(func=_cmd_map)

    sw = command("sweep", "run a sweep file (scenarios x seeds x drivers x modes) on Ray")
    sw.add_argument(
        "sweep", metavar="SWEEP.yaml", help="sweep file (examples in offroad/assets/sweeps)"
    )
    sw.add_argument(
        "--out", default="out/sweep", help="output folder (results.jsonl, tables, plot)"
    )
    runner_args(sw, default_backend="auto")
    sw.add_argument(
        "--num-cpus", type=_count, default=None, help="CPUs of a local Ray (default: the cores)"
    )
    sw.set_defaults(func=_cmd_sweep)

    ds = command(
        "dataset",
        "generate a labelled LiDAR dataset: SemanticKITTI-style points and labels, poses, "
        "ORAD-3D voxels (all, and those the beams reached) and the online map, from "
        "closed-loop drives in randomised worlds; resumable",
    )
    ds.add_argument(
        "--frames", type=_count, required=True, help="frames wanted (whole sequences: rounded up)"
    )
    ds.add_argument("--out", required=True, help="dataset folder (its card: OUT/README.md)")
    ds.add_argument(
        "--config",
        metavar="DATASET.yaml",
        help="generator config: sequences, drivers, splits, domain randomisation (default: "
        "offroad/assets/dataset/default.yaml)",
    )
    runner_args(ds, default_backend="auto")
    ds.add_argument(
        "--num-cpus", type=_count, default=None, help="CPUs of a local Ray (default: the cores)"
    )
    ds.set_defaults(func=_cmd_dataset)

    train = command("train", "train a learned driver (PPO with a near-goals-first curriculum)")
    env_args(train, "out/train")
    train.add_argument("--algo", default="ppo", choices=["ppo"], help="learning algorithm")
    train.add_argument(
        "--hparams",
        metavar="PPO.yaml",
        help="training recipe (PPO hyperparameters, curriculum, evaluation, checkpoints; "
        "example in offroad/assets/hparams/ppo.yaml); the options below override it",
    )
    train.add_argument(
        "--timesteps", type=_count, help="env steps to train (default: the recipe's, 100000)"
    )
    train.add_argument(
        "--n-envs",
        type=_count,
        help="parallel envs (default: the recipe's, 8; the recipe's vec_env says whether "
        "they run in this process or one process each)",
    )
    train.add_argument(
        "--checkpoint-every", type=_count, help="env steps between checkpoints (default: 10000)"
    )
    train.add_argument(
        "--eval-every",
        type=_int_at_least(0),
        help="env steps between held-out evaluations, 0 for the end only (default: 10000)",
    )
    train.add_argument("--eval-episodes", type=_count, help="episodes per evaluation (default: 10)")
    train.add_argument(
        "--no-curriculum", action="store_true", help="sample the full goal range from the start"
    )
    train.set_defaults(func=_cmd_train)

    ev = command("eval", "evaluate a trained PPO model (the run table)")
    env_args(ev, "out/eval")
    ev.add_argument(
        "--model",
        default=None,
        help="path to a saved model.zip (default: the policy shipped for --mode, "
        "ground_truth when --mode is not given)",
    )
    ev.add_argument("--episodes", type=_count, default=5, help="number of episodes")
    runner_args(ev, default_backend="serial")
    ev.add_argument("--jobs", type=_count, default=None, help="CPUs of a local Ray (ray backend)")
    from offroad.envs.hparams import EVAL_SEEDS

    ev.set_defaults(func=_cmd_eval, seed=EVAL_SEEDS.start)  # held-out worlds

    sc = command("scenario", "scripted scenarios with expected outcomes")
    sc.add_argument(
        "action",
        choices=["list", "run", "run-all"],
        help="list the scenarios, run one (with a GIF per run), or run all (a table)",
    )
    sc.add_argument("name", nargs="?", help="scenario name or YAML path (for run)")
    sc.add_argument(
        "--driver",
        help="only the runs of this driver (astar, astar-occupancy, astar-unknown-lethal, "
        "random); default: every run",
    )
    sc.add_argument("--out", default="out/scenarios", help="output folder (GIF, JSON, table)")
    sc.add_argument("--jobs", type=_count, default=1, help="parallel processes")
    record_args(sc, "NAME-DRIVER.mcap")
    sc.set_defaults(func=_cmd_scenario)
    return parser


def _compiles_here(args: argparse.Namespace) -> bool:
    """Commands that run the kernels in this process (scenario jobs > 1 run elsewhere)."""
    if args.command == "scenario":
        return args.action != "list" and args.jobs <= 1
    return True


def _prepare_out(out: str) -> None:
    """Check before any work that ``--out`` is, or can be made, a writable folder."""
    import tempfile
    from pathlib import Path

    path = Path(out)
    if path.exists() and not path.is_dir():
        raise ValueError(f"--out {out}: exists and is not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError as exc:
        raise ValueError(f"--out {out}: not a writable folder ({exc.strerror})") from None


def _check_before_work(args: argparse.Namespace) -> None:
    """Fail fast on what would otherwise fail after the work: the output folder and the
    world config."""
    if args.command == "scenario" and args.action == "list":
        return
    if getattr(args, "out", None):
        _prepare_out(args.out)
    if args.command == "dataset":
        if args.config:
            _dataset_config(args.config)
    elif getattr(args, "config", None):
        from offroad.sim.config import WorldConfig

        WorldConfig.from_yaml(args.config)


def _dataset_config(path: str):
    from offroad.envs.dataset_config import DatasetConfig
    from offroad.mapping.config_base import load_yaml

    return load_yaml(DatasetConfig, path, "dataset config")


def _one_line(exc: BaseException, limit: int = 500) -> str:
    """An error as one line for the terminal (cut to ``limit`` characters)."""
    if isinstance(exc, (ValueError, LookupError)) and not isinstance(exc, UnicodeError):
        text = str(exc)
    elif isinstance(exc, OSError) and exc.strerror:
        text = f"{exc.filename}: {exc.strerror}" if exc.filename else exc.strerror
    elif isinstance(exc, RecursionError):
        text = "input nested too deeply"
    elif isinstance(exc, MemoryError):
        text = "out of memory"
    else:
        text = f"{type(exc).__name__}: {exc} (--debug shows the traceback)"
    text = " ".join(text.split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def main(argv: list[str] | None = None) -> int:
    """Run the ``offroad`` command line; returns the exit code (2 on any error, with one
    line ``offroad: error: ...`` on stderr; ``--debug`` raises instead)."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    args = build_parser().parse_args(argv)
    try:
        _check_before_work(args)
        if _compiles_here(args):
            from offroad.envs.compile_report import compile_report
            from offroad.envs.warmup import CompileHelper, cache_is_cold

            with (
                CompileHelper() as helper,
                compile_report(print, on_first_compile=helper.start, announce=cache_is_cold()),
            ):
                return args.func(args)
        return args.func(args)
    except KeyboardInterrupt:
        print("offroad: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        if args.debug:
            raise
        print(f"offroad: error: {_one_line(exc)}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
