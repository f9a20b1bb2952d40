"""Experiments at scale: one runner for every many-episode job.

A sweep is a list of :class:`RunSpec`: a generated-world episode or a scenario run, a
seed, a driver, an observation mode and overrides. :func:`run_sweep` executes them on a
backend and streams one JSON line per finished run into ``OUT/results.jsonl``:

* ``ray`` (the default where Ray is installed): one Ray task per run, on a local Ray
  started with one CPU per core, dashboard off, bound to the loopback address; or on an
  existing cluster (``address``, or ``RAY_ADDRESS``). A task past its wall-time limit is
  cancelled (``timeout``); a task whose worker dies is retried once, then recorded as
  ``lost``.
* ``serial``: in this process, one run after the other (for debugging; no wall-time
  limit).

Each row keeps its run ``status`` (``ok``, ``error``, ``timeout``, ``lost``) apart from
the episode's end cause. Only this process writes the results, each line appended,
flushed and fsynced; a torn last line is ignored on reading, and a sweep run again into
the same folder skips the runs it has. The same spec gives the same metrics whatever
the backend, the worker and the order: every run builds its world and driver from its
own seed.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
import traceback
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from offroad.mapping.config_base import Section, load_yaml

if TYPE_CHECKING:
    from offroad.envs.recording import RecordOptions

#: Most runs in one sweep file.
MAX_RUNS = 100_000
#: Run statuses, apart from the episode's end cause.
STATUSES = ("ok", "error", "timeout", "lost")
#: Metrics aggregated per condition (means with bootstrap confidence intervals).
AGGREGATED = ("success", "spl", "collisions", "time", "path_length")


class RunSpec(BaseModel):
    """One run of a sweep.

    Attributes:
        kind: ``episode`` (a generated world, the env's own sampling from ``seed``) or
            ``scenario`` (run ``run`` of the scripted scenario ``scenario``).
        seed: Episode seed (``episode`` kind).
        driver: Driver name (``offroad run --driver``), ``episode`` kind; for scenarios
            the scenario's run defines the driver and this is its name.
        mode: Observation mode (``episode`` kind; scenarios set their own).
        scenario, run: The scenario and the index of its run (``scenario`` kind).
        world: ``WorldConfig`` overrides (``episode`` kind).
        env: Extra ``OffRoadNav-v0`` keyword arguments (``episode`` kind), e.g.
            ``goal_distance``.
        fidelity_every_s: Also score an ``online`` episode's maps every this many seconds
            of sim time (the row's ``fidelity_series``); None: at the end only.
        fidelity_crop: Also score the observation's ``grid`` crop at every step
            (``map_crop_*``, see :mod:`offroad.envs.fidelity`).
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    kind: Literal["episode", "scenario"] = "episode"
    seed: int = 0
    driver: str = "astar"
    mode: Literal["online", "ground_truth", "lidar"] = "online"
    scenario: str | None = None
    run: int = Field(0, ge=0)
    world: dict[str, Any] = Field(default_factory=dict)
    env: dict[str, Any] = Field(default_factory=dict)
    fidelity_every_s: float | None = Field(None, gt=0.0, allow_inf_nan=False)
    fidelity_crop: bool = False

    def key(self) -> str:
        """Stable id of the spec (its canonical JSON, hashed; fields added since the first
        version count only when set, so earlier results keep their keys)."""
        data = self.model_dump(mode="json")
        for name, default in (("fidelity_every_s", None), ("fidelity_crop", False)):
            if data[name] == default:
                del data[name]
        text = json.dumps(data, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def condition(self) -> str:
        """The condition it belongs to (what its seeds are aggregated over)."""
        if self.kind == "scenario":
            return f"{self.scenario}/{self.driver}"
        parts = [f"{k}={v}" for k, v in sorted(self.env.items())]
        if self.world:
            text = json.dumps(self.world, sort_keys=True)
            short = hashlib.sha256(text.encode()).hexdigest()[:8]
            parts.append(f"world={text}" if len(text) <= 40 else f"world#{short}")
        return f"{self.driver}/{self.mode}" + (f"/{','.join(parts)}" if parts else "")


class SeedRange(Section):
    """Seeds ``start, start + 1, ..., stop - 1``."""

    start: int
    stop: int

    @model_validator(mode="after")
    def _nonempty(self) -> SeedRange:
        if not self.stop > self.start:
            raise ValueError(f"stop must exceed start, got start {self.start}, stop {self.stop}")
        if self.stop - self.start > MAX_RUNS:
            raise ValueError(f"at most {MAX_RUNS} seeds, got {self.stop - self.start}")
        return self

    def seeds(self) -> list[int]:
        return list(range(self.start, self.stop))


class EpisodeSweep(Section):
    """Generated-world episodes: seeds, and overrides common to all of them.

    Attributes:
        seeds: A list of seeds, or ``{start, stop}``.
        world: ``WorldConfig`` overrides (validated when the run builds its world).
        env: ``OffRoadNav-v0`` keyword arguments, e.g. ``goal_distance: [8, 15]``.
        fidelity_every_s: Score the ``online`` maps every this many seconds of sim time
            too (each row's ``fidelity_series``); by default at the end only.
        fidelity_crop: Score the observation crop at every step too (``map_crop_*``).
    """

    seeds: list[int] | SeedRange
    world: dict[str, Any] = Field(default_factory=dict)
    env: dict[str, Any] = Field(default_factory=dict)
    fidelity_every_s: float | None = Field(None, gt=0.0, allow_inf_nan=False)
    fidelity_crop: bool = False

    def seed_list(self) -> list[int]:
        return self.seeds.seeds() if isinstance(self.seeds, SeedRange) else list(self.seeds)


class SweepConfig(Section):
    """A sweep file: every combination of its episodes (or scenarios), drivers and modes.

    Attributes:
        name: Shown in the reports.
        episodes: Generated-world episodes, each with every driver in every mode.
        scenarios: Scenario names (or ``all``); each scenario runs its own runs whose
            driver is in ``drivers`` (all of them when ``drivers`` is not given).
        drivers: Driver names (``offroad run --driver``).
        modes: Observation modes of the episodes.
        timeout_s: Wall-time limit of one run, seconds.
    """

    name: str = "sweep"
    episodes: EpisodeSweep | None = None
    scenarios: list[str] | Literal["all"] = Field(default_factory=list)
    drivers: list[str] | None = None
    modes: list[Literal["online", "ground_truth", "lidar"]] = Field(
        default_factory=lambda: ["online"]
    )
    timeout_s: float = Field(900.0, gt=0.0, allow_inf_nan=False)

    @model_validator(mode="after")
    def _something_to_run(self) -> SweepConfig:
        if self.episodes is None and not self.scenarios:
            raise ValueError("a sweep needs episodes or scenarios")
        if self.drivers is not None and not self.drivers:
            raise ValueError("drivers must not be empty")
        n_runs = len(self.specs())
        if n_runs > MAX_RUNS:
            raise ValueError(f"at most {MAX_RUNS} runs, got {n_runs}")
        return self

    @field_validator("scenarios")
    @classmethod
    def _known_scenarios(cls, v):
        from offroad.envs.scenario import list_scenarios

        if v == "all":
            return v
        known = list_scenarios()
        for name in v:
            if name not in known:
                raise ValueError(f"unknown scenario {name!r} (known: {', '.join(known)})")
        return v

    @classmethod
    def from_yaml(cls, path) -> SweepConfig:
        return load_yaml(cls, path, "sweep")

    def specs(self) -> list[RunSpec]:
        """Every run of the sweep, in a fixed order."""
        from offroad.envs.scenario import list_scenarios, load_scenario

        out = []
        if self.episodes is not None:
            e = self.episodes
            for driver in self.drivers or ["astar"]:
                for mode in self.modes:
                    for seed in e.seed_list():
                        out.append(
                            RunSpec(
                                seed=seed,
                                driver=driver,
                                mode=mode,
                                world=e.world,
                                env=e.env,
                                fidelity_every_s=e.fidelity_every_s,
                                fidelity_crop=e.fidelity_crop,
                            )
                        )
        names = list_scenarios() if self.scenarios == "all" else self.scenarios
        for name in names:
            for i, run in enumerate(load_scenario(name).runs):
                if self.drivers is None or run.driver.name in self.drivers:
                    out.append(
                        RunSpec(kind="scenario", scenario=name, run=i, driver=run.driver.name)
                    )
        return out


def code_version() -> str:
    """``git describe`` of the source tree, or the installed package version."""
    import subprocess

    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(
            ["git", "describe", "--always", "--dirty", "--tags"],
            cwd=here,
            capture_output=True,
            text=True,
            timeout=5,
        )
        if out.returncode == 0 and out.stdout.strip():
            return out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        pass
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("offroad-testbed")
    except PackageNotFoundError:
        return "unknown"


# ---------------------------------------------------------------------- one run
def execute(spec: RunSpec, record: RecordOptions | None = None) -> dict:
    """Run one spec in this process; its metrics (JSON-safe) and end cause.

    ``record``: also write the run as a ROS 2 recording (:mod:`offroad.envs.recording`)
    into its folder (``SEED.mcap`` for an episode, ``NAME-DRIVER.mcap`` for a scenario
    run) or, for one run, its ``.mcap`` file.
    """
    if spec.kind == "scenario":
        return _execute_scenario(spec, record)
    return _execute_episode(spec, record)


def _execute_episode(spec: RunSpec, record: RecordOptions | None = None) -> dict:
    import gymnasium as gym

    from offroad import envs
    from offroad.envs.drivers import make_driver_by_name
    from offroad.envs.fidelity import FidelityProbe
    from offroad.envs.train import evaluate
    from offroad.sim.config import WorldConfig

    kwargs = dict(spec.env)
    if "goal_distance" in kwargs:
        kwargs["goal_distance"] = tuple(kwargs["goal_distance"])
    if spec.world:
        kwargs["world_config"] = WorldConfig.model_validate(spec.world)
    env = gym.make(envs.ENV_ID, observation_mode=spec.mode, **kwargs)
    probe = None
    if spec.mode == "online":
        env = probe = FidelityProbe(env, every_s=spec.fidelity_every_s, crop=spec.fidelity_crop)
    if record is not None:
        env = record.wrap(env)
    try:
        driver = make_driver_by_name(spec.driver, env, seed=spec.seed)
        at_end = None if probe is None else (lambda e, tally: probe.score())
        row = evaluate(env, driver, 1, seed=spec.seed, at_end=at_end)[0]
    finally:
        env.close()
    row = {k: _plain(v) for k, v in row.items() if k not in ("episode",)}
    if probe is not None and spec.fidelity_every_s is not None:
        row["fidelity_series"] = [{k: _plain(v) for k, v in e.items()} for e in probe.series]
    return row


def _execute_scenario(spec: RunSpec, record: RecordOptions | None = None) -> dict:
    from offroad.envs.scenario import run_scenario

    trace = run_scenario(spec.scenario, spec.run, logs=record)
    skip = ("poses", "scenario", "driver", "recordings")
    row = {k: _plain(v) for k, v in trace.items() if k not in skip}
    row["success"] = bool(trace["status"] == "reached")
    return row


def _plain(v):
    """JSON-safe scalar."""
    if isinstance(v, (np.bool_, bool)):
        return bool(v)
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.floating, float)):
        return float(v) if math.isfinite(float(v)) else None
    if isinstance(v, np.ndarray):
        return v.tolist()
    return v if isinstance(v, (int, str, type(None), list, dict)) else str(v)


def _run_row(
    spec: RunSpec, record: RecordOptions | None = None, job: Callable | None = None
) -> dict:
    """The result row of one run: never raises (an error is a row)."""
    t = time.perf_counter()
    try:
        metrics = (job or execute)(spec, record)
        status, error, tb = "ok", None, None
    except Exception as exc:  # a run that raises is recorded, the sweep goes on
        metrics, status = {}, "error"
        error = f"{type(exc).__name__}: {exc}"
        tb = traceback.format_exc()
    return {
        "status": status,
        "error": error,
        "traceback": tb,
        "metrics": metrics,
        "end_cause": metrics.get("end_cause"),
        "wall_s": time.perf_counter() - t,
    }


# ---------------------------------------------------------------------- results
class ResultStore:
    """``OUT/results.jsonl``: one JSON line per finished run, appended by this process
    only, flushed and fsynced. The folder is checked for writing before any run."""

    def __init__(self, out: str | Path) -> None:
        self.out = Path(out)
        self.path = self.out / "results.jsonl"
        try:
            self.out.mkdir(parents=True, exist_ok=True)
            with open(self.path, "a"):
                pass
        except OSError as exc:
            raise ValueError(f"--out {str(out)!r} is not writable: {exc.strerror}") from None

    def rows(self) -> list[dict]:
        """Every complete row (a torn or corrupt line is ignored)."""
        out = []
        with open(self.path, encoding="utf-8", errors="replace") as f:
            for line in f:
                try:
                    row = json.loads(line)
                except json.JSONDecodeError:
                    continue
                if isinstance(row, dict) and "key" in row:
                    out.append(row)
        return out

    def finished(self) -> set[str]:
        return {r["key"] for r in self.rows()}

    def append(self, row: dict) -> None:
        line = json.dumps(row, allow_nan=False) + "\n"
        with open(self.path, "rb+") as f:
            f.seek(0, os.SEEK_END)
            if f.tell():  # a torn last line gets its end, so this row starts fresh
                f.seek(-1, os.SEEK_END)
                if f.read(1) != b"\n":
                    f.write(b"\n")
            f.write(line.encode())
            f.flush()
            os.fsync(f.fileno())


# ---------------------------------------------------------------------- backends
def ray_available() -> bool:
    try:
        import ray  # noqa: F401
    except ImportError:
        return False
    return True


def init_ray(address: str | None = None, num_cpus: int | None = None):
    """Connect to ``address`` (or ``RAY_ADDRESS``), or start a local Ray: one CPU per
    core, dashboard off, quiet, and bound to the loopback address only (Ray binds to the
    machine's network interface by default). Returns the ``ray`` module."""
    address = address or os.environ.get("RAY_ADDRESS")
    if not address:
        # read by Ray when imported: a local Ray then binds to 127.0.0.1
        os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
    import ray

    if ray.is_initialized():
        return ray
    if address:
        ray.init(address=address, logging_level="ERROR", log_to_driver=False)
        return ray
    _keep_local_ray_on_loopback()
    ray.init(
        num_cpus=num_cpus or os.cpu_count() or 1,
        include_dashboard=False,
        log_to_driver=False,
        logging_level="ERROR",
    )
    return ray


def _keep_local_ray_on_loopback() -> None:
    """Where Ray was imported before ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0`` was set,
    apply the setting it read at import (its node address lookup reads it per call)."""
    try:
        from ray._private import ray_constants
    except ImportError:
        return
    if getattr(ray_constants, "ENABLE_RAY_CLUSTER", False):
        ray_constants.ENABLE_RAY_CLUSTER = False


def _run_serial(
    specs: list[RunSpec],
    emit: Callable[[RunSpec, dict], None],
    record: RecordOptions | None,
    job: Callable | None,
) -> None:
    for spec in specs:
        emit(spec, _run_row(spec, record, job))


def _run_ray(
    specs: list[RunSpec],
    emit: Callable[[RunSpec, dict], None],
    timeout_s: float,
    address: str | None,
    num_cpus: int | None,
    record: RecordOptions | None,
    job: Callable | None,
) -> None:
    ray = init_ray(address, num_cpus)
    from ray.exceptions import GetTimeoutError, RayError, TaskCancelledError

    remote = ray.remote(num_cpus=1, max_retries=1, retry_exceptions=False)(_run_row)
    slots = max(1, int(ray.cluster_resources().get("CPU", 1)))
    queue = list(specs)
    running: dict[Any, tuple[RunSpec, float]] = {}
    while queue or running:
        while queue and len(running) < slots:  # submit as slots free: the clock is fair
            spec = queue.pop(0)
            running[remote.remote(spec, record, job)] = (spec, time.monotonic())
        ready, _ = ray.wait(list(running), num_returns=1, timeout=0.2)
        for ref in ready:
            spec, t0 = running.pop(ref)
            try:
                row = ray.get(ref)
            except (TaskCancelledError, GetTimeoutError):
                row = _failed("timeout", f"past the {timeout_s:g} s limit", t0)
            except RayError as exc:  # the worker died twice (one retry)
                row = _failed("lost", f"{type(exc).__name__}: {str(exc)[:300]}", t0)
            emit(spec, row)
        now = time.monotonic()
        for ref, (spec, t0) in list(running.items()):
            if now - t0 > timeout_s:
                ray.cancel(ref, force=True)
                running.pop(ref)
                emit(spec, _failed("timeout", f"past the {timeout_s:g} s limit", t0))


def _failed(status: str, error: str, t0: float) -> dict:
    return {
        "status": status,
        "error": error,
        "traceback": None,
        "metrics": {},
        "end_cause": None,
        "wall_s": time.monotonic() - t0,
    }


def run_sweep(
    specs: Iterable[RunSpec],
    out: str | Path,
    *,
    backend: str = "auto",
    timeout_s: float = 900.0,
    address: str | None = None,
    num_cpus: int | None = None,
    progress: bool = False,
    record: RecordOptions | None = None,
    say: Callable[[str], None] = print,
    job: Callable | None = None,
) -> list[dict]:
    """Run every spec not yet in ``OUT/results.jsonl``; every row of the sweep.

    Args:
        specs: The runs.
        out: Output folder (checked for writing first).
        backend: ``ray``, ``serial`` or ``auto`` (Ray where installed).
        timeout_s: Wall-time limit of one run, seconds (Ray backend).
        address: Ray cluster address (default: ``RAY_ADDRESS``, else a local Ray).
        num_cpus: CPUs of a local Ray (default: the machine's cores).
        progress: Show a progress bar of finished runs, failures apart.
        record: Record each run as a ROS 2 bag (see :func:`execute`; on a cluster, into a
            folder every node can write to).
        say: Where one-line notices go.
        job: What runs one spec: ``job(spec, record) -> metrics`` (None:
            :func:`execute`); a module-level function, so that Ray workers can import
            it. Specs are any pydantic models with a ``key()``.

    Returns:
        The rows of ``specs`` (finished before or now), in the order of ``specs``.
    """
    specs = list(specs)
    if backend not in ("auto", "ray", "serial"):
        raise ValueError(f"backend must be 'ray', 'serial' or 'auto', got {backend!r}")
    if not (math.isfinite(timeout_s) and timeout_s > 0):
        raise ValueError(f"timeout_s must be finite and > 0, got {timeout_s!r}")
    store = ResultStore(out)
    if backend == "ray" and not ray_available():
        raise ValueError("--backend ray needs Ray: pip install 'offroad-testbed[sweep]'")
    if backend == "auto":
        backend = "ray" if ray_available() else "serial"
        if backend == "serial":
            say("Ray is not installed: running serially (pip install 'offroad-testbed[sweep]')")
    done = store.finished()
    unique = {s.key(): s for s in specs}
    todo = [s for k, s in unique.items() if k not in done]
    version = code_version()
    from tqdm import tqdm

    bar = tqdm(total=len(todo), desc="runs", unit="run", disable=not progress)
    failures = 0

    def emit(spec: RunSpec, row: dict) -> None:
        nonlocal failures
        store.append(
            {"key": spec.key(), "spec": spec.model_dump(mode="json"), "version": version, **row}
        )
        failures += row["status"] != "ok"
        bar.update(1)
        bar.set_postfix(failed=failures)

    if todo:
        if backend == "ray":
            _run_ray(todo, emit, timeout_s, address, num_cpus, record, job)
        else:
            _run_serial(todo, emit, record, job)
    bar.close()
    by_key = {r["key"]: r for r in store.rows()}
    return [by_key[s.key()] for s in specs if s.key() in by_key]


# ---------------------------------------------------------------------- aggregates
def bootstrap_ci(
    values: np.ndarray, n_resamples: int = 2000, seed: int = 0
) -> tuple[float, float, float]:
    """Mean and 95% percentile-bootstrap interval of ``values`` (seeded: the same values
    give the same interval)."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return float("nan"), float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    means = rng.choice(v, size=(n_resamples, v.size), replace=True).mean(axis=1)
    lo, hi = np.percentile(means, [2.5, 97.5])
    return float(v.mean()), float(lo), float(hi)


def aggregate(rows: list[dict]) -> list[dict]:
    """Per condition: runs, failures by status, end causes, and each metric of
    :data:`AGGREGATED` (and the ``map_*`` metrics) as mean with a 95% bootstrap CI."""
    groups: dict[str, list[dict]] = {}
    for r in rows:
        groups.setdefault(RunSpec.model_validate(r["spec"]).condition(), []).append(r)
    out = []
    for cond, rs in groups.items():
        ok = [r for r in rs if r["status"] == "ok"]
        entry: dict[str, Any] = {"condition": cond, "runs": len(rs)}
        for st in STATUSES[1:]:
            entry[st] = sum(r["status"] == st for r in rs)
        causes: dict[str, int] = {}
        for r in ok:
            causes[str(r["end_cause"])] = causes.get(str(r["end_cause"]), 0) + 1
        entry["end_causes"] = ", ".join(f"{k} {v}" for k, v in sorted(causes.items()))
        names = list(AGGREGATED) + sorted(
            {k for r in ok for k in r["metrics"] if k.startswith("map_") and k != "map_known_cells"}
        )
        for name in names:
            vals = [r["metrics"].get(name) for r in ok]
            vals = [float(v) for v in vals if isinstance(v, (int, float, bool))]
            entry[name], entry[f"{name}_lo"], entry[f"{name}_hi"] = bootstrap_ci(np.array(vals))
        out.append(entry)
    return out


def results_parquet(flat: list[dict]) -> bytes | None:
    """The flat result rows as a Parquet file (bytes), or None without ``pyarrow``.

    A column is bool if every value is, int64 or float64 if every value is a number
    (float64 as soon as one is a float), else string (non-strings as JSON); missing
    values are nulls.
    """
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return None
    names = list(dict.fromkeys(k for row in flat for k in row))
    columns = {}
    for name in names:
        values = [row.get(name) for row in flat]
        present = [v for v in values if v is not None]
        if present and all(isinstance(v, bool) for v in present):
            columns[name] = pa.array(values, pa.bool_())
        elif present and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in present
        ):
            exact = all(isinstance(v, int) for v in present)
            columns[name] = pa.array(values, pa.int64() if exact else pa.float64())
        else:
            text = [v if v is None or isinstance(v, str) else json.dumps(v) for v in values]
            columns[name] = pa.array(text, pa.string())
    sink = pa.BufferOutputStream()
    pq.write_table(pa.table(columns), sink)
    return sink.getvalue().to_pybytes()


def write_reports(rows: list[dict], out: str | Path) -> dict[str, Path]:
    """``results.csv`` and, with ``pyarrow``, ``results.parquet`` (one row per run),
    ``aggregates.csv``, ``aggregates.md``, ``aggregates.png`` and, for runs scored at
    intervals, ``fidelity.csv`` (:func:`fidelity_table`) in ``out``; their paths."""
    import csv
    import io

    from offroad.mapping.atomic import atomic_write_bytes

    out = Path(out)
    paths = {}
    flat = []
    for r in rows:
        f = {"key": r["key"], "status": r["status"], "end_cause": r["end_cause"]}
        f.update(
            {f"spec_{k}": json.dumps(v) if isinstance(v, dict) else v for k, v in r["spec"].items()}
        )
        f.update({k: v for k, v in r["metrics"].items() if k != "fidelity_series"})
        f.update({"wall_s": r["wall_s"], "version": r["version"], "error": r["error"]})
        flat.append(f)
    agg = aggregate(rows)
    tables = [("results.csv", flat), ("aggregates.csv", agg)]
    series = fidelity_table(rows)
    if series:
        tables.append(("fidelity.csv", series))
    for name, table in tables:
        buf = io.StringIO()
        fields = list(dict.fromkeys(k for t in table for k in t))
        w = csv.DictWriter(buf, fieldnames=fields)
        w.writeheader()
        w.writerows(table)
        paths[name] = out / name
        atomic_write_bytes(paths[name], buf.getvalue().encode())
    parquet = results_parquet(flat)
    if parquet is not None:
        paths["results.parquet"] = out / "results.parquet"
        atomic_write_bytes(paths["results.parquet"], parquet)
    paths["aggregates.md"] = out / "aggregates.md"
    atomic_write_bytes(paths["aggregates.md"], aggregates_markdown(agg).encode())
    paths["aggregates.png"] = out / "aggregates.png"
    atomic_write_bytes(paths["aggregates.png"], aggregates_plot(agg))
    return paths


def fidelity_table(rows: list[dict]) -> list[dict]:
    """The map fidelity series of the runs that have one (``fidelity_every_s``), one row
    per run and time: key, condition, seed, time [s] and the scores."""
    out = []
    for r in rows:
        spec = RunSpec.model_validate(r["spec"])
        for entry in (r.get("metrics") or {}).get("fidelity_series") or []:
            out.append({"key": r["key"], "condition": spec.condition(), "seed": spec.seed, **entry})
    return out


def aggregates_markdown(agg: list[dict]) -> str:
    def ci(e, k, fmt):
        return f"{e[k]:{fmt}} [{e[k + '_lo']:{fmt}}, {e[k + '_hi']:{fmt}}]"

    lines = [
        "| condition | runs | failed | success | SPL | collisions | time [s] | path [m] | "
        "end causes |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for e in agg:
        failed = e["error"] + e["timeout"] + e["lost"]
        lines.append(
            f"| {e['condition']} | {e['runs']} | {failed} | {ci(e, 'success', '.2f')} | "
            f"{ci(e, 'spl', '.2f')} | {ci(e, 'collisions', '.1f')} | {ci(e, 'time', '.1f')} | "
            f"{ci(e, 'path_length', '.1f')} | {e['end_causes']} |"
        )
    maps = sorted(
        {k for e in agg for k in e if k.startswith("map_") and not k.endswith(("_lo", "_hi"))}
    )
    if maps:
        lines += ["", "| condition | " + " | ".join(maps) + " |", "|---" * (len(maps) + 1) + "|"]
        for e in agg:
            lines.append(
                f"| {e['condition']} | " + " | ".join(ci(e, m, ".3f") for m in maps) + " |"
            )
    return (
        "\n".join(lines) + "\n\nMeans with 95% bootstrap intervals over the runs with status ok.\n"
    )


def _middle_ellipsis(text: str, width: int) -> str:
    """``text`` cut to ``width`` characters by an ellipsis in the middle."""
    if len(text) <= width:
        return text
    keep = width - 1
    return text[: keep // 2] + "\u2026" + text[len(text) - (keep - keep // 2) :]


def aggregates_plot(agg: list[dict]) -> bytes:
    """PNG: success and SPL per condition, side by side, with 95% intervals."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    # long conditions (a model path, a world hash) shortened in the middle on the axis;
    # aggregates.csv keeps them whole
    names = [_middle_ellipsis(e["condition"], 32) for e in agg]
    x = np.arange(len(names))
    fig, ax = plt.subplots(figsize=(max(6.0, 1.4 * len(names) + 2), 4.2))
    for k, (metric, color) in enumerate((("success", "#4c9f38"), ("spl", "#3b6fb6"))):
        mean = np.array([e[metric] for e in agg], dtype=float)
        err = np.array(
            [[e[metric] - e[f"{metric}_lo"], e[f"{metric}_hi"] - e[metric]] for e in agg]
        ).T
        ax.bar(
            x + (k - 0.5) * 0.38,
            np.nan_to_num(mean),
            0.38,
            yerr=np.nan_to_num(err),
            capsize=4,
            color=color,
            label=metric.upper() if metric == "spl" else metric,
        )
    ax.set_xticks(x, names, rotation=20, ha="right")
    ax.set_ylim(0.0, 1.05)
    ax.set_ylabel("mean over runs (95% bootstrap interval)")
    ax.set_title("Sweep: success and SPL per condition")
    ax.legend(loc="lower right")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    return buf.getvalue()
