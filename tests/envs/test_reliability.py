"""Reliability: cross-process determinism, config fuzzing, atomic writes."""

import hashlib
import json
import os
import stat
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from offroad.mapping.atomic import atomic_write, atomic_write_bytes

DIGEST_SCRIPT = textwrap.dedent(
    """
    import hashlib, json, sys
    import numpy as np
    from offroad.envs.offroad_nav import OffRoadNavEnv
    from offroad.mapping.config import MapperConfig
    from offroad.sim.config import WorldConfig

    kw = json.loads(sys.argv[1])
    kw["world_config"] = WorldConfig.model_validate(kw["world_config"])
    # every layer, the 3D voxels on their own thread
    env = OffRoadNavEnv(**kw, mapper_config=MapperConfig(threads=2))
    h = {k: hashlib.sha256() for k in ("obs", "maps", "qpos", "rewards")}
    obs, _ = env.reset(seed=5)
    actions = np.random.default_rng(1).uniform(-1, 1, (25, 2)).astype(np.float32)
    for a in actions:
        obs, r, *_ = env.step(a)
        for k in sorted(obs):
            h["obs"].update(obs[k].tobytes())
        h["rewards"].update(np.float64(r).tobytes())
        h["qpos"].update(env.world.data.qpos.tobytes())
    h["maps"].update(np.ascontiguousarray(env.maps.mapper.occupancy2d.logodds).tobytes())
    h["maps"].update(np.ascontiguousarray(env.maps.mapper.voxels.logodds).tobytes())
    h["maps"].update(np.ascontiguousarray(env.maps.mapper.elevation.mean).tobytes())
    print(json.dumps({k: v.hexdigest() for k, v in h.items()}))
    """
)


def _digest_in_subprocess(hash_seed: int):
    from .conftest import SMALL_KW

    kw = dict(SMALL_KW, world_config=SMALL_KW["world_config"].model_dump(mode="json"))
    out = subprocess.run(
        [sys.executable, "-c", DIGEST_SCRIPT, json.dumps(kw)],
        capture_output=True,
        text=True,
        check=True,
        timeout=300,
        env={**os.environ, "PYTHONHASHSEED": str(hash_seed)},
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_two_processes_give_bit_identical_observations_maps_trajectories_rewards():
    # Different hash seeds: nothing may depend on dict/set iteration order.
    a = _digest_in_subprocess(1)
    b = _digest_in_subprocess(2)
    assert a == b
    assert set(a) == {"obs", "maps", "qpos", "rewards"}


# ---------------------------------------------------------------------- config fuzzing
scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**6), 10**6),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=8),
)
keys = st.sampled_from(
    [
        "seed",
        "terrain",
        "size",
        "resolution",
        "objects",
        "rocks",
        "count",
        "lidar",
        "preset",
        "mission",
        "start",
        "goal",
        "runs",
        "expect",
        "world",
        "driver",
        "bogus",
        "time_limit",
        "ramps",
        "grade_deg",
        "occupancy",
        "p_hit",
        "costmap",
        "placed",
        "kind",
        "planner",
        "follower",
        "cost_weight",
        "unknown_cost",
    ]
)
trees = st.recursive(
    scalars,
    lambda children: st.one_of(
        st.lists(children, max_size=4), st.dictionaries(keys, children, max_size=5)
    ),
    max_leaves=20,
)


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=trees)
def test_arbitrary_yaml_only_ever_raises_validation_errors(tmp_path, data):
    from offroad.envs.scenario import load_scenario
    from offroad.mapping.config import MapperConfig
    from offroad.planning.config import PlanningConfig
    from offroad.sim.config import WorldConfig

    path = tmp_path / "fuzz.yaml"
    path.write_text(yaml.safe_dump(data))
    for load in (
        WorldConfig.from_yaml,
        load_scenario,
        MapperConfig.from_yaml,
        PlanningConfig.from_yaml,
    ):
        try:
            load(path)
        except ValueError as exc:
            assert str(path) in str(exc)


@pytest.mark.parametrize("text", ["a: [1, 2", "\t- x: :", "key: !!python/object:os.system 1"])
def test_malformed_yaml_is_a_clear_error(tmp_path, text):
    from offroad.sim.config import WorldConfig

    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ValueError, match="bad.yaml"):
        WorldConfig.from_yaml(path)


# ---------------------------------------------------------------------- atomic writes
def test_crash_mid_write_leaves_old_file_intact_and_no_temp_files(tmp_path):
    target = tmp_path / "map.npz"
    atomic_write_bytes(target, b"old contents")

    def crashing_writer(f):
        f.write(b"half of the new")
        raise KeyboardInterrupt("killed mid-write")

    with pytest.raises(KeyboardInterrupt):
        atomic_write(target, crashing_writer)
    assert target.read_bytes() == b"old contents"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["map.npz"]


def test_map_file_writes_are_atomic(tmp_path, monkeypatch):
    from offroad.mapping.grid import GridSpec
    from offroad.mapping.io import load_npz, save_npz

    grid = GridSpec((0.0, 0.0), 0.5, (4, 3))
    path = tmp_path / "layers.npz"
    save_npz(path, grid, {"cost": np.ones((4, 3), np.float32)})
    before = path.read_bytes()

    def boom(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez_compressed", boom)
    monkeypatch.setattr(np, "savez", boom)
    with pytest.raises(OSError):
        save_npz(path, grid, {"cost": np.zeros((4, 3), np.float32)})
    assert path.read_bytes() == before
    monkeypatch.undo()
    loaded = load_npz(path)
    assert hashlib.sha256(before).hexdigest() == hashlib.sha256(path.read_bytes()).hexdigest()
    assert loaded is not None


# ---------------------------------------------------------------------- file permissions
def test_written_files_get_plain_open_permissions(tmp_path):
    old = os.umask(0o027)
    try:
        new = atomic_write_bytes(tmp_path / "new.bin", b"x")
        assert stat.S_IMODE(new.stat().st_mode) == 0o640
    finally:
        os.umask(old)
    replaced = tmp_path / "replaced.bin"
    replaced.write_bytes(b"old")
    replaced.chmod(0o604)
    atomic_write_bytes(replaced, b"new")
    assert stat.S_IMODE(replaced.stat().st_mode) == 0o604 and replaced.read_bytes() == b"new"


def test_only_stale_temporaries_are_cleaned_up(tmp_path):
    import socket

    host = "".join(c if c.isalnum() or c == "-" else "_" for c in socket.gethostname())[:64]
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    dead = tmp_path / f".map.npz.{host}.{gone.pid}.abc123.tmp"
    live = tmp_path / f".map.npz.{host}.{os.getpid()}.def456.tmp"
    other_host = tmp_path / f".map.npz.elsewhere.{gone.pid}.ghi789.tmp"
    old = tmp_path / ".map.npz.elsewhere.1.jkl012.tmp"
    unrelated = tmp_path / ".other.npz.x.1.abc.tmp"
    for p in (dead, live, other_host, old, unrelated):
        p.write_bytes(b"partial")
    two_days = time.time() - 2 * 24 * 3600
    os.utime(old, (two_days, two_days))
    atomic_write_bytes(tmp_path / "map.npz", b"data")
    assert not dead.exists() and not old.exists()
    assert live.exists() and other_host.exists() and unrelated.exists()
