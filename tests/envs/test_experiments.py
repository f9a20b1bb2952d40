"""The experiment runner: backends, failures, resume, reports and the sweep file."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from offroad.envs import experiments
from offroad.envs.experiments import (
    ResultStore,
    RunSpec,
    SweepConfig,
    bootstrap_ci,
    run_sweep,
    write_reports,
)

QUICK = {"goal_distance": [5.0, 8.0]}


def quick(seed: int, driver: str = "astar") -> RunSpec:
    return RunSpec(seed=seed, driver=driver, mode="ground_truth", env=QUICK)


@pytest.fixture
def loopback_ray(monkeypatch):
    """A two-node Ray cluster on 127.0.0.1 (one CPU each), torn down after the test."""
    monkeypatch.setenv("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")  # before Ray's import
    ray = pytest.importorskip("ray")
    from ray.cluster_utils import Cluster

    experiments._keep_local_ray_on_loopback()  # where Ray was imported before the setting
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1})
    cluster.add_node(num_cpus=1)
    # the workers import this folder's test drivers (py:sweep_drivers:...)
    here = os.path.dirname(os.path.abspath(__file__))
    paths = os.pathsep.join(p for p in (here, os.environ.get("PYTHONPATH", "")) if p)
    ray.init(
        address=cluster.address,
        include_dashboard=False,
        log_to_driver=False,
        runtime_env={"env_vars": {"PYTHONPATH": paths}},
    )
    try:
        assert {n["NodeManagerAddress"] for n in ray.nodes()} == {"127.0.0.1"}
        assert len(ray.nodes()) == 2
        yield ray
    finally:
        ray.shutdown()
        cluster.shutdown()


def test_ray_cluster_gives_the_serial_metrics(loopback_ray, tmp_path):
    specs = [quick(1), quick(2), quick(3, "random")]
    on_ray = run_sweep(specs, tmp_path / "ray", backend="ray", timeout_s=300)
    serial = run_sweep(specs, tmp_path / "serial", backend="serial")
    assert [r["status"] for r in on_ray] == ["ok"] * 3
    for a, b in zip(on_ray, serial, strict=True):
        assert a["key"] == b["key"] and a["metrics"] == b["metrics"]
    assert any(r["metrics"]["success"] for r in serial)


def test_failed_and_hung_runs_are_recorded_and_the_rest_finish(loopback_ray, tmp_path):
    # the run that finishes uses the random driver: nothing to compile in a fresh worker
    specs = [
        quick(1, "random"),
        quick(2, "py:sweep_drivers:broken"),
        quick(3, "py:sweep_drivers:sleepy"),
    ]
    rows = run_sweep(specs, tmp_path, backend="ray", timeout_s=45)
    by_driver = {r["spec"]["driver"]: r for r in rows}
    assert by_driver["random"]["status"] == "ok"
    broken = by_driver["py:sweep_drivers:broken"]
    assert broken["status"] == "error" and "does not build" in broken["error"]
    assert "RuntimeError" in broken["traceback"]
    hung = by_driver["py:sweep_drivers:sleepy"]
    assert hung["status"] == "timeout" and hung["wall_s"] >= 45
    assert len(ResultStore(tmp_path).rows()) == 3


def test_resume_runs_only_the_missing_runs(tmp_path, monkeypatch):
    ran = []
    real = experiments.execute
    monkeypatch.setattr(
        experiments,
        "execute",
        lambda spec, record=None: ran.append(spec.seed) or real(spec, record),
    )
    first = run_sweep([quick(1)], tmp_path, backend="serial")
    # an interrupted write leaves a torn last line
    with open(tmp_path / "results.jsonl", "a") as f:
        f.write('{"key": "abc", "status": "o')
    rows = run_sweep([quick(1), quick(2)], tmp_path, backend="serial")
    assert ran == [1, 2]  # seed 1 ran once
    assert rows[0] == first[0] and [r["spec"]["seed"] for r in rows] == [1, 2]
    lines = (tmp_path / "results.jsonl").read_text().splitlines()
    assert len(lines) == 3 and json.loads(lines[-1])["spec"]["seed"] == 2
    assert run_sweep([quick(2), quick(1)], tmp_path, backend="serial") == rows[::-1]
    assert ran == [1, 2]


def test_an_unwritable_out_fails_before_any_run(tmp_path, monkeypatch):
    ran = []
    monkeypatch.setattr(experiments, "execute", lambda spec, record=None: ran.append(spec))
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(ValueError, match="not writable"):
        run_sweep([quick(1)], blocker / "out", backend="serial")
    assert ran == []


def test_without_ray_the_runner_says_so_and_runs_serially(tmp_path, monkeypatch):
    monkeypatch.setattr(experiments, "ray_available", lambda: False)
    monkeypatch.setattr(
        experiments, "execute", lambda spec, record=None: {"success": True, "end_cause": "goal"}
    )
    said = []
    rows = run_sweep([quick(1)], tmp_path, say=said.append)
    assert len(said) == 1 and "serially" in said[0] and rows[0]["status"] == "ok"
    with pytest.raises(ValueError, match=r"offroad-testbed\[sweep\]"):
        run_sweep([quick(2)], tmp_path, backend="ray")


def test_online_runs_score_their_maps(tmp_path):
    spec = RunSpec(seed=4, driver="astar", mode="online", env=QUICK)
    (row,) = run_sweep([spec], tmp_path, backend="serial")
    m = row["metrics"]
    for k in (
        "map_occupancy_agreement",
        "map_lethal_precision",
        "map_lethal_recall",
        "map_coverage",
    ):
        assert 0.0 <= m[k] <= 1.0, k
    assert m["map_occupancy_agreement"] > 0.8 and m["map_coverage"] > 0.5
    assert 0.0 <= m["map_elevation_rmse"] < 1.0


def test_reports_and_intervals(tmp_path, monkeypatch):
    rng = np.random.default_rng(3)
    outcomes = iter(rng.random(40) < 0.7)
    monkeypatch.setattr(
        experiments,
        "execute",
        lambda spec, record=None: {
            "success": bool(next(outcomes)),
            "spl": 0.5,
            "end_cause": "goal",
        },
    )
    specs = [quick(s, d) for d in ("astar", "random") for s in range(20)]
    rows = run_sweep(specs, tmp_path, backend="serial")
    paths = write_reports(rows, tmp_path)
    md = paths["aggregates.md"].read_text()
    assert "astar/ground_truth" in md and "random/ground_truth" in md
    assert paths["aggregates.png"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    agg = experiments.aggregate(rows)
    for e in agg:
        assert e["runs"] == 20 and e["success_lo"] <= e["success"] <= e["success_hi"]
        assert e["spl"] == e["spl_lo"] == e["spl_hi"] == 0.5
    assert bootstrap_ci(np.arange(10.0)) == bootstrap_ci(np.arange(10.0))
    # the Parquet table holds what the CSV holds, with typed columns
    import csv

    import pyarrow.parquet as pq

    table = pq.read_table(paths["results.parquet"])
    with open(paths["results.csv"], newline="") as f:
        csv_rows = list(csv.DictReader(f))
    assert table.num_rows == len(csv_rows) == 40
    assert table.column_names == list(csv_rows[0])
    assert str(table.schema.field("success").type) == "bool"
    assert str(table.schema.field("spec_seed").type) == "int64"
    assert str(table.schema.field("spl").type) == "double"
    got = table.to_pylist()
    assert [r["key"] for r in got] == [r["key"] for r in csv_rows]
    assert [str(r["success"]) for r in got] == [r["success"] for r in csv_rows]


def test_parquet_columns_take_the_type_every_value_fits():
    parquet = experiments.results_parquet(
        [{"a": 1, "b": True, "c": "x", "d": 1}, {"a": 2.5, "b": None, "c": {"k": 1}}]
    )
    import io

    import pyarrow.parquet as pq

    table = pq.read_table(io.BytesIO(parquet))
    assert table.to_pylist() == [
        {"a": 1.0, "b": True, "c": "x", "d": 1},
        {"a": 2.5, "b": None, "c": '{"k": 1}', "d": None},
    ]


def test_sweep_file_expands_every_combination(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(
        "episodes: {seeds: {start: 10, stop: 13}, env: {goal_distance: [5, 8]}}\n"
        "drivers: [astar, random]\nmodes: [online, ground_truth]\nscenarios: [ditch]\n"
    )
    specs = SweepConfig.from_yaml(path).specs()
    assert len(specs) == 2 * 2 * 3 + 1
    assert len({s.key() for s in specs}) == len(specs)


@pytest.mark.parametrize(
    "text, field",
    [
        ("episodes: {seeds: {start: 5, stop: 2}}", "episodes.seeds"),
        ("episodes: {seeds: [1]}\nmodes: [sideways]", "modes.0"),
        ("scenarios: [no_such_scenario]", "scenarios"),
        ("episodes: {seeds: [1]}\ntimeout_s: -1", "timeout_s"),
        ("episodes: {seeds: [1]}\nworkers: 3", "workers"),
        ("drivers: [astar]", "a sweep needs episodes or scenarios"),
    ],
)
def test_bad_sweep_files_name_the_file_and_field(tmp_path, text, field):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ValueError) as err:
        SweepConfig.from_yaml(path)
    msg = str(err.value)
    assert str(path) in msg and field in msg and "\n" not in msg


def test_cli_sweep_writes_the_tables(tmp_path, monkeypatch):
    from offroad.envs.cli import main

    monkeypatch.setattr(
        experiments, "execute", lambda spec, record=None: {"success": True, "end_cause": "goal"}
    )
    path = tmp_path / "s.yaml"
    path.write_text("episodes: {seeds: [1, 2]}\ndrivers: [random]\n")
    assert main(["sweep", str(path), "--out", str(tmp_path / "o"), "--backend", "serial"]) == 0
    for name in (
        "results.jsonl",
        "results.csv",
        "aggregates.md",
        "aggregates.csv",
        "aggregates.png",
    ):
        assert (tmp_path / "o" / name).stat().st_size > 0, name
    assert os.path.exists(tmp_path / "o" / "aggregates.png")
