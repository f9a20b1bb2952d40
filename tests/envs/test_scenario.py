import numpy as np
import pytest
import yaml

from offroad.envs.scenario import (
    Region,
    check_buildable,
    list_scenarios,
    load_scenario,
    results_table,
    run_scenario,
)

SCENARIOS = list_scenarios()
RUNS = [(name, i) for name in SCENARIOS for i in range(len(load_scenario(name).runs))]


def test_at_least_ten_scenarios_including_the_required_ones():
    required = {
        "open_meadow",
        "rock_field",
        "bush_corridor",
        "steep_hill",
        "gentle_ramp",
        "ditch",
        "narrow_gap",
        "dead_end",
        "forest",
        "mud_and_water",
        "over_the_hill",
    }
    assert required <= set(SCENARIOS)


@pytest.mark.slow
@pytest.mark.parametrize(("name", "index"), RUNS, ids=[f"{n}-{i}" for n, i in RUNS])
def test_scenario_closed_loop_meets_its_expectations(name, index, tmp_path):
    trace = run_scenario(name, index, out=tmp_path)
    assert trace["passed"], f"{name} [{trace['driver']}]: {trace['verdict']}"
    assert not trace["sim_unstable"]
    assert (tmp_path / f"{name}-{trace['driver']}.json").exists()


def test_bush_and_slope_cases_compare_both_cost_models():
    for name in ("bush_corridor", "steep_hill"):
        drivers = {r.driver.costs for r in load_scenario(name).runs}
        assert drivers == {"traversability", "occupancy"}


def _write(tmp_path, data, name="s.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data) if not isinstance(data, str) else data)
    return path


BASE = {"mission": {"start": [-5, 0, 0], "goal": [5, 0]}, "world": {"terrain": {"size": 20.0}}}


@pytest.mark.parametrize(
    ("patch", "needle"),
    [
        ({"bogus": 1}, "bogus"),
        (
            {"mission": {"start": [-5, 0, 0], "goal": [5, 0], "time_limit": -3}},
            "mission.time_limit",
        ),
        ({"mission": {"start": [-5, 0, 0], "goal": "here"}}, "mission.goal"),
        ({"mission": {"start": [-5, 0, 0], "goal": [5, 0], "lidar": "vlp99"}}, "mission.lidar"),
        (
            {"runs": [{"expect": {"reach_goal": {"within": "soon"}}}]},
            "runs.0.expect.reach_goal.within",
        ),
        ({"runs": [{"expect": {"never_enter": [{"box": [1, 1, 0, 0]}]}}]}, "never_enter"),
        ({"runs": [{"driver": {"costs": "vibes"}}]}, "runs.0.driver.costs"),
        ({"runs": [{"driver": {"planner": "dijkstra"}}]}, "runs.0.driver.planner"),
        ({"runs": [{"driver": {"kind": "random", "planner": "rrt_star"}}]}, "astar driver only"),
        ({"world": {"terrain": {"size": -20.0}}}, "terrain.size"),
        ({"world": {"terrain": {"size": 20.0, "unknown_key": 3}}}, "terrain.unknown_key"),
        ({"mission": {"start": [-50, 0, 0], "goal": [5, 0]}}, "mission.start"),
    ],
)
def test_bad_scenario_files_name_file_key_and_value(tmp_path, patch, needle):
    data = {**BASE, **patch}
    path = _write(tmp_path, data)
    with pytest.raises(ValueError) as info:
        load_scenario(path)
    msg = str(info.value)
    assert str(path) in msg and needle in msg


def test_unreadable_and_non_mapping_files(tmp_path):
    with pytest.raises(ValueError, match="cannot read"):
        load_scenario(_write(tmp_path, "mission: [unclosed\n"))
    with pytest.raises(ValueError, match="must be a mapping"):
        load_scenario(_write(tmp_path, "- 1\n- 2\n", "list.yaml"))
    with pytest.raises(FileNotFoundError, match="no scenario named 'nope'"):
        load_scenario("nope")


def test_goal_inside_a_rock_cannot_be_built(tmp_path):
    data = {
        **BASE,
        "world": {
            "terrain": {"size": 20.0},
            "objects": {
                "rocks": {"count": 0},
                "bushes": {"count": 0},
                "trees": {"count": 0},
                "placed": [{"kind": "rock", "position": [5, 0], "size": 1.8}],
            },
        },
    }
    path = _write(tmp_path, data)
    with pytest.raises(ValueError, match=r"mission.goal \(5.0, 0.0\) lies inside a rock"):
        run_scenario(path)
    sc = load_scenario(path)
    assert sc.name == "s"
    with pytest.raises(ValueError):
        from offroad.envs.maps import GroundTruthMaps
        from offroad.sim.world import World

        world = World(sc.world_config())
        check_buildable(sc, world, GroundTruthMaps(world))


def test_regions_and_table():
    box = Region(box=(0, 0, 2, 1))
    circle = Region(circle=(0, 0, 1))
    assert box.contains([[1, 0.5], [3, 0]]).tolist() == [True, False]
    assert circle.contains([[0.5, 0.5], [1, 1]]).tolist() == [True, False]
    with pytest.raises(ValueError):
        Region()
    table = results_table(
        [
            {
                "scenario": "a",
                "driver": "astar",
                "passed": False,
                "verdict": "goal not reached",
                "time": 3.0,
                "path_length": 1.0,
                "collisions": 0,
                "max_tilt_deg": 1.0,
            }
        ]
    )
    assert "| a | astar | FAIL | goal not reached |" in table


def _trace(**kw):
    base = {
        "success_time": None,
        "final_distance": 5.0,
        "status": "no_path",
        "reason": "every route crosses a drop-off that cannot be descended (9 cells)",
        "collisions": 0,
        "no_path_time": 3.0,
        "poses": np.zeros((2, 2)),
        "path_length": 1.0,
        "max_tilt_deg": 1.0,
        "end_cause": "no_path",
    }
    return {**base, **kw}


def test_end_cause_and_reason_expectations_check_the_status_itself():
    from offroad.envs.scenario import Run, evaluate_run

    run = Run.model_validate(
        {
            "expect": {
                "report_no_path": {"within": 10},
                "end_cause": "no_path",
                "reason_contains": "drop-off",
            }
        }
    )
    assert evaluate_run(run, _trace()) == (True, "all expectations met")
    # report_no_path alone also passes on stuck; end_cause does not
    passed, verdict = evaluate_run(run, _trace(status="stuck", end_cause="stuck", reason="x"))
    assert not passed
    assert "ended by stuck, not no_path" in verdict and "lacks 'drop-off'" in verdict
    with pytest.raises(ValueError, match="end_cause"):
        Run.model_validate({"expect": {"end_cause": "fell_off"}})


def test_a_run_can_override_the_mapper_and_bad_overrides_name_the_key(tmp_path):
    from offroad.envs.offroad_nav import OffRoadNavEnv, env_mapper

    world = {**BASE["world"], "objects": {k: {"count": 0} for k in ("rocks", "bushes", "trees")}}
    data = {**BASE, "world": world, "runs": [{"mapper": {"dropoff": {"enabled": False}}}]}
    sc = load_scenario(_write(tmp_path, data))
    assert env_mapper(sc.runs[0].mapper).dropoff.enabled is False
    assert env_mapper(None).dropoff.enabled is True
    bad = {**BASE, "world": world, "runs": [{"mapper": {"dropoff": {"shadow_cost": 7}}}]}
    with pytest.raises(ValueError, match=r"dropoff\.shadow_cost.*got 7"):
        load_scenario(_write(tmp_path, bad, "bad.yaml"))
    with pytest.raises(ValueError, match="nosuch"):
        OffRoadNavEnv(mapper_config={"nosuch": {}})
