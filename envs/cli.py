"""The offroad command line: demo, run, train, eval, scenario and snapshot.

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

    kw: dict = {"observation_mode": args.mode}
    if getattr(args, "config", None):
        kw["world_config"] = WorldConfig.from_yaml(args.config)
    if getattr(args, "goal_distance", None):
        kw["goal_distance"] = tuple(args.goal_distance)
    return kw


def _cmd_demo(args: argparse.Namespace) -> int:
    from offroad.envs.demo import run_demo

    run_demo(
        seed=args.seed,
        out=args.out,
        max_steps=args.max_steps,
        env_kwargs=_env_kwargs(args),
        third_person=not args.no_render,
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


def _cmd_run(args: argparse.Namespace) -> int:
    import gymnasium as gym

    from offroad import envs
    from offroad.envs.drivers import make_driver_by_name
    from offroad.envs.train import evaluate

    env = gym.make(envs.ENV_ID, **_env_kwargs(args))
    driver = make_driver_by_name(args.driver, env, seed=args.seed)
    rows = evaluate(env, driver, args.episodes, seed=args.seed, progress=True)
    print(_write_table(rows, args.out, f"{args.driver} on OffRoadNav-v0 ({args.mode})"))
    print(f"wrote {args.out}/metrics.md and {args.out}/metrics.csv")
    return 0


def _cmd_train(args: argparse.Namespace) -> int:
    from offroad.envs.train import train_ppo

    if args.algo != "ppo":
        raise ValueError(f"--algo {args.algo!r}: only 'ppo' is supported")
    train_ppo(
        timesteps=args.timesteps,
        out=args.out,
        env_kwargs=_env_kwargs(args),
        n_envs=args.n_envs,
        seed=args.seed,
        curriculum=not args.no_curriculum,
        subprocess=args.n_envs > 1,
    )
    print(f"wrote {args.out}/model.zip and checkpoints in {args.out}/checkpoints")
    return 0


def _cmd_eval(args: argparse.Namespace) -> int:
    args.driver = f"ppo:{args.model}"
    return _cmd_run(args)


def _scenario_job(job):
    from offroad.envs.scenario import run_scenario

    name, index, out, record = job
    return run_scenario(name, index, out=out, record=record)


def _scenario_jobs(names, driver, out, record):
    from offroad.envs.scenario import load_scenario

    jobs = []
    for name in names:
        sc = load_scenario(name)
        picked = [i for i, r in enumerate(sc.runs) if driver in (None, r.driver.name)]
        if not picked and driver is not None:
            known = sorted({r.driver.name for r in sc.runs})
            raise ValueError(f"scenario {name!r} has no run with driver {driver!r} ({known})")
        jobs += [(name, i, out, record) for i in picked]
    return jobs


def _run_jobs(jobs, n_jobs):
    from tqdm import tqdm

    if n_jobs > 1:
        import multiprocessing as mp

        with mp.get_context("spawn").Pool(n_jobs) as pool:
            return list(tqdm(pool.imap(_scenario_job, jobs), total=len(jobs), desc="scenarios"))
    return [_scenario_job(j) for j in tqdm(jobs, desc="scenarios")]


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
        names = [args.name]
    else:
        names = list_scenarios()
    traces = _run_jobs(
        _scenario_jobs(names, args.driver, args.out, args.action == "run"), args.jobs
    )
    table = results_table(traces)
    print(table)
    if args.out:
        from pathlib import Path

        from offroad.mapping.atomic import atomic_write_bytes

        atomic_write_bytes(Path(args.out) / "results.md", table.encode())
    return 0 if all(t["passed"] for t in traces) else 1


DESCRIPTION = """\
Off-road navigation testbed. Every command runs on a seeded world (the same seed gives
the same world and the same result); --config WORLD.yaml changes the world (an
example ships as offroad/assets/world.yaml).

The first run compiles the numba kernels once (cached afterwards) and says so."""

DRIVERS_HELP = (
    "astar (A* on the traversability costmap), astar-occupancy (A* on occupancy alone: "
    "every occupied cell is an obstacle, slopes are invisible), random, or ppo:PATH "
    "(a saved stable-baselines3 PPO model)"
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
            default="online",
            choices=["online", "ground_truth", "lidar"],
            help="observation mode: maps built online from the LiDAR, privileged "
            "ground-truth maps, or raw LiDAR ranges",
        )
        p.add_argument(
            "--goal-distance",
            type=float,
            nargs=2,
            metavar=("MIN", "MAX"),
            help="range of start-to-goal distances to sample, metres (default: 0.3 and "
            "0.6 times the terrain size, 30 60 on the default 100 m world)",
        )

    snap = command("snapshot", "build a world, scan once, write images and the scan")
    world_args(snap, "out/snapshot", "world seed")
    snap.add_argument("--no-render", action="store_true", help="skip the MuJoCo render")
    snap.set_defaults(func=_cmd_snapshot)

    demo = command("demo", "one closed-loop A* episode: GIF, map PNGs, metrics.json")
    env_args(demo, "out/demo")
    demo.add_argument("--max-steps", type=_count, default=1500, help="step budget (0.1 s each)")
    demo.add_argument("--no-render", action="store_true", help="skip the third-person view")
    demo.set_defaults(func=_cmd_demo)

    run = command("run", "run a driver for N episodes, write a metrics table (MD and CSV)")
    env_args(run, "out/run")
    run.add_argument("--driver", default="astar", help=DRIVERS_HELP)
    run.add_argument("--episodes", type=_count, default=5, help="number of episodes")
    run.set_defaults(func=_cmd_run)

    train = command("train", "train a learned driver (PPO with a near-goals-first curriculum)")
    env_args(train, "out/train")
    train.add_argument("--algo", default="ppo", choices=["ppo"], help="learning algorithm")
    train.add_argument("--timesteps", type=_count, default=100_000, help="env steps to train")
    train.add_argument("--n-envs", type=_count, default=1, help="parallel envs (processes if > 1)")
    train.add_argument(
        "--no-curriculum", action="store_true", help="sample the full goal range from the start"
    )
    train.set_defaults(func=_cmd_train)

    ev = command("eval", "evaluate a trained PPO model (the run table)")
    env_args(ev, "out/eval")
    ev.add_argument("--model", required=True, help="path to a saved model.zip")
    ev.add_argument("--episodes", type=_count, default=5, help="number of episodes")
    ev.set_defaults(func=_cmd_eval)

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
    if getattr(args, "config", None):
        from offroad.sim.config import WorldConfig

        WorldConfig.from_yaml(args.config)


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
