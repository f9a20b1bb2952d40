"""Compile a run's numba kernels in a second process while the run starts.

On a fresh install every kernel an episode uses compiles on its first call, one after
another, in the one process of the run: about 45 s on a 2-core machine, most of a first
``offroad demo``. Compiling is single-threaded, so a second core sits idle meanwhile.

:class:`CompileHelper` starts a helper process that runs :func:`warm_up`: the run's
later stages (driver and planners, then the online mapper and the observation crop) on a
small synthetic map, with the env's default configuration (or the one it is given), so
that numba compiles the same kernels with the same argument types and writes them to its
on-disk cache. The run itself starts with the world build; by the time it reaches those
stages it loads most of them from the cache instead of compiling them. Results are
unchanged: a kernel loaded from the cache is the code the run would have compiled.

The CLI starts the helper at once when the cache is cold, or else when the run's first
kernel compiles (so never on a warm run), and stops it when the run ends. Set
``OFFROAD_PARALLEL_COMPILE=0`` to compile in the run's process only.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import threading

import numpy as np

#: Environment variable that turns the helper off (``0``).
SWITCH = "OFFROAD_PARALLEL_COMPILE"

#: Kernels :func:`warm_up` compiles, looked up to tell a cold cache at once
#: (``(module, name)``; a test checks that warm_up compiles each).
SENTINELS = (
    ("offroad.planning.dstar_lite", "_compute_shortest_path"),
    ("offroad.mapping.insert2d", "insert_scan_2d_band"),
    ("offroad.mapping.traversability", "_recompute_kernel"),
)


def cache_is_cold() -> bool:
    """Whether a :data:`SENTINELS` kernel is not in numba's on-disk cache yet."""
    import importlib

    from offroad.envs.compile_report import is_cached

    return not all(
        is_cached(getattr(importlib.import_module(module), name)) for module, name in SENTINELS
    )


def warm_up(
    *,
    mapper: dict | None = None,
    planning: dict | None = None,
    map_resolution: float = 0.2,
    grid_size: int = 64,
    grid_resolution: float = 0.25,
) -> None:
    """Run the episode stages after the world build once on a synthetic 20 m map.

    The arguments are those of the run (:class:`~offroad.envs.offroad_nav.OffRoadNavEnv`
    keywords), so the kernels compile for the same configuration and argument types.

    Args:
        mapper: Mapper configuration (a :class:`~offroad.mapping.config.MapperConfig`
            dump), None for the env's default
            (:func:`~offroad.envs.offroad_nav.default_env_mapper`).
        planning: Planning configuration (a
            :class:`~offroad.planning.config.PlanningConfig` dump), None for the defaults.
        map_resolution: Cell size of the env's 2D maps, metres.
        grid_size: Cells per side of the egocentric observation crop.
        grid_resolution: Cell size of the crop, metres.
    """
    from offroad.envs.maps import OnlineMaps
    from offroad.envs.observations import EgoGridObservation
    from offroad.envs.offroad_nav import default_env_mapper
    from offroad.mapping.config import MapperConfig
    from offroad.mapping.grid import GridSpec
    from offroad.mapping.sweep import beam_directions, points_from_ranges, sweep_to_mapper_input
    from offroad.planning.config import PlanningConfig, make_driver

    grid = GridSpec.from_extent((-10.0, -10.0), (10.0, 10.0), map_resolution)
    rng = np.random.default_rng(0)
    # 1. driver and planners (a run needs them last): A* on the first query, D* Lite
    # repairs on the later ones, smoothing, shortcuts and the follower
    driver = make_driver(PlanningConfig.model_validate(planning or {}))
    costmap = rng.integers(0, 120, grid.shape).astype(np.uint8)  # graded costs
    pose2d = np.array([-8.0, -8.0, 0.0])
    goal = np.array([8.0, 8.0])
    for k in range(4):
        costmap[40 + 5 * k : 50 + 5 * k, 30:70] = 254  # a wall that moves: repairs
        driver.step(grid, costmap, pose2d, goal, 10.0 * k, speed=0.5)
    # 2. the online mapper on a synthetic sweep of the ground, taken the env's way
    # (envs.maps.sweep_input): an organised sensor-frame cloud, NaN rows for the
    # no-returns, placed by the base pose and the mount, the pattern read-only
    config = default_env_mapper() if mapper is None else MapperConfig.model_validate(mapper)
    maps = OnlineMaps.on_grid(grid, config)
    az = np.linspace(-np.pi, np.pi, 720, endpoint=False)
    el = np.radians(np.linspace(-15.0, 15.0, 16))
    dirs = beam_directions(el, az)
    dirs.flags.writeable = False
    mount_z = 0.4
    ranges = np.where(dirs[:, 2] < -0.01, -0.7 / np.minimum(dirs[:, 2], -0.01), np.inf)
    hit = ranges < 25.0
    points = points_from_ranges(ranges, hit, dirs)
    labels = np.where(hit, rng.integers(1, 4, hit.size), 0).astype(np.uint8)
    base = (np.array([0.0, 0.0, 0.7 - mount_z]), np.array([1.0, 0.0, 0.0, 0.0]))
    mount = (np.array([0.0, 0.0, mount_z]), np.array([1.0, 0.0, 0.0, 0.0]))
    crop = EgoGridObservation(size=grid_size, resolution=grid_resolution)
    for _ in range(2):
        maps.fuse(
            sweep_to_mapper_input(
                points,
                base,
                mount,
                labels=labels,
                no_return_directions=dirs,
                max_range=30.0,
            )
        )
        maps.costmap("traversability")
        maps.costmap("occupancy")
        # 3. the observation crop
        crop.observe(maps, np.array([0.0, 0.0, 0.3]), 0.3)


class CompileHelper:
    """A helper process that runs :func:`warm_up`, started at most once.

    Args:
        kwargs: :func:`warm_up` keywords for this run (JSON-serialisable).
    """

    def __init__(self, kwargs: dict | None = None) -> None:
        self.kwargs = dict(kwargs or {})
        self._process: subprocess.Popen | None = None
        self._lock = threading.Lock()

    @property
    def enabled(self) -> bool:
        """False where ``OFFROAD_PARALLEL_COMPILE=0``."""
        return os.environ.get(SWITCH, "1") != "0"

    @property
    def started(self) -> bool:
        return self._process is not None

    def start(self) -> None:
        """Start the helper (once; nothing if it is disabled)."""
        with self._lock:
            if self._process is not None or not self.enabled:
                return
            self._process = subprocess.Popen(
                [sys.executable, "-m", "offroad.envs.warmup", json.dumps(self.kwargs)],
                stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )

    def stop(self) -> None:
        """Stop the helper if it still runs, and reap it."""
        with self._lock:
            helper, self._process = self._process, None
        if helper is None:
            return
        if helper.poll() is None:
            helper.terminate()
            try:
                helper.wait(timeout=_STOP_WAIT)
            except subprocess.TimeoutExpired:
                helper.kill()
        helper.wait()

    def __enter__(self) -> CompileHelper:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


#: Seconds a helper gets to stop cleanly before it is killed.
_STOP_WAIT = 2.0


class _Stop(Exception):
    """Raised in the helper on SIGTERM. An ``Exception`` (not a ``BaseException``), so
    numba's cache writer removes its temporary file on the way out."""


#: Seconds after which a stop that could not unwind is raised again.
_RETRY_S = 0.005


def _stop(signum, frame) -> None:
    raise _Stop(f"signal {signum}")


def _stop_hook(default):
    """A ``sys.unraisablehook`` for the helper. A signal can land while the main thread
    runs a Python callback that C called (numba's LLVM object cache is one); ``_Stop``
    cannot unwind through C, so Python would print it as ignored and compile on. This
    hook swallows it and raises it again ``_RETRY_S`` later (``SIGALRM``), until it lands
    in a frame it can leave; any other unraisable goes to ``default``."""

    def hook(unraisable) -> None:
        if isinstance(unraisable.exc_value, _Stop):
            signal.setitimer(signal.ITIMER_REAL, _RETRY_S)
            return
        default(unraisable)

    return hook


def _install_stop() -> None:
    """SIGTERM (and the retry's SIGALRM) raise :class:`_Stop` in the helper."""
    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGALRM, _stop)
    sys.unraisablehook = _stop_hook(sys.unraisablehook)


def main(argv: list[str] | None = None) -> int:
    """Helper process entry: ``python -m offroad.envs.warmup '{json keywords}'``."""
    _install_stop()
    args = sys.argv[1:] if argv is None else argv
    with contextlib.suppress(_Stop):  # stopped: the run no longer needs the rest
        warm_up(**(json.loads(args[0]) if args else {}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
