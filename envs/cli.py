"""The ``offroad`` command line."""

from __future__ import annotations

import argparse
import os
import sys


def _cmd_snapshot(args: argparse.Namespace) -> int:
    from envs.snapshot import snapshot
    from sim.config import WorldConfig

    config = WorldConfig.from_yaml(args.config) if args.config else None
    steps = snapshot(args.seed, args.out, config=config, render=not args.no_render)
    width = max(len(name) for name, _, _ in steps)
    for name, seconds, detail in steps:
        print(f"{name:<{width}}  {seconds * 1e3:9.1f} ms  {detail}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="offroad", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    snap = sub.add_parser("snapshot", help="build a world, scan once, write images and the scan")
    snap.add_argument("--seed", type=int, default=0, help="world seed (default 0)")
    snap.add_argument("--out", default="out/snapshot", help="output folder")
    snap.add_argument("--config", help="WorldConfig YAML file (default: the built-in world)")
    snap.add_argument("--no-render", action="store_true", help="skip the MuJoCo render")
    snap.set_defaults(func=_cmd_snapshot)
    return parser


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, FileNotFoundError) as exc:
        print(f"offroad: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
