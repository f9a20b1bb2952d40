"""The compile helper's workload covers an episode's kernels, and the helper stops."""

from __future__ import annotations

import importlib
import subprocess
import sys
import types

import pytest

from offroad.envs import warmup
from offroad.envs.compile_report import kernel_dispatchers
from offroad.envs.drivers import PlannerDriver
from offroad.envs.offroad_nav import OffRoadNavEnv

WATCHED = ("offroad.mapping", "offroad.planning", "offroad.envs")


def _signatures() -> dict:
    return {d: set(d.signatures) for d in kernel_dispatchers(WATCHED)}


def test_warm_up_compiles_every_kernel_an_online_episode_needs_after_the_world():
    warmup.warm_up()
    for module, name in warmup.SENTINELS:
        assert getattr(importlib.import_module(module), name).signatures, name
    before = _signatures()
    env = OffRoadNavEnv(goal_distance=(8.0, 12.0))
    obs, info = env.reset(seed=3)
    driver = PlannerDriver(env)
    for _ in range(40):
        obs, _, terminated, truncated, info = env.step(driver.act(obs, info))
        if terminated or truncated:
            break
    env.close()
    missed = [
        f"{d.py_func.__module__}.{d.py_func.__qualname__}"
        for d, sigs in _signatures().items()
        if set(d.signatures) - before.get(d, set())
    ]
    assert missed == [], "kernels the helper does not compile (or compiles for other types)"


def test_the_helper_is_one_process_and_stops(monkeypatch):
    started: list[list[str]] = []
    real_popen = subprocess.Popen

    def popen(cmd, **kw):
        started.append(cmd)
        # a stand-in that runs until stopped, ignoring nothing: SIGTERM ends it
        return real_popen([sys.executable, "-c", "import time; time.sleep(60)"], **kw)

    monkeypatch.setattr(warmup.subprocess, "Popen", popen)
    monkeypatch.delenv(warmup.SWITCH, raising=False)
    with warmup.CompileHelper({"map_resolution": 0.2}) as helper:
        helper.start()
        helper.start()
        process = helper._process
        assert process.poll() is None
    assert len(started) == 1
    assert started[0][1:3] == ["-m", "offroad.envs.warmup"]
    assert process.returncode is not None  # reaped
    assert not helper.started


def test_the_switch_turns_the_helper_off(monkeypatch):
    monkeypatch.setenv(warmup.SWITCH, "0")
    monkeypatch.setattr(warmup.subprocess, "Popen", pytest.fail)
    with warmup.CompileHelper() as helper:
        helper.start()
    assert not helper.started


def test_the_helper_entry_stops_cleanly_on_sigterm(tmp_path):
    # the real entry point: SIGTERM while it works ends it with status 0 and no traceback
    proc = subprocess.Popen(
        [sys.executable, "-m", "offroad.envs.warmup", '{"map_resolution": 0.25}'],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    try:
        import time

        time.sleep(3.0)
        proc.terminate()
        out, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode in (0, -15), err.decode()[-500:]
    assert b"Traceback" not in err


def test_a_stop_that_lands_in_a_c_callback_is_raised_again_outside(monkeypatch, capfd):
    # SIGTERM can arrive while numba's LLVM calls back into Python; the stop raised there
    # cannot unwind through C. It must not print as "Exception ignored", and must stop
    # the helper once it is back in Python
    import ctypes
    import signal
    import time

    handlers = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGALRM)}
    monkeypatch.setattr(sys, "unraisablehook", sys.unraisablehook)
    try:
        warmup._install_stop()
        callback = ctypes.CFUNCTYPE(None)(lambda: warmup._stop(signal.SIGTERM, None))
        t = time.perf_counter()
        with pytest.raises(warmup._Stop):
            callback()
            while time.perf_counter() - t < 5.0:
                pass
        assert time.perf_counter() - t < 1.0
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        for s, h in handlers.items():
            signal.signal(s, h)
    assert "Exception ignored" not in capfd.readouterr().err


def test_other_unraisables_reach_the_default_hook():
    seen = []
    hook = warmup._stop_hook(seen.append)
    hook(types.SimpleNamespace(exc_value=ValueError("x")))
    assert len(seen) == 1
