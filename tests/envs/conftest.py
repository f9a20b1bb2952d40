"""A small, quick world for env tests (40 m, a few objects, goals 10-15 m away)."""

from __future__ import annotations

import os

import pytest

# Ray reads this when imported: a local Ray or a test cluster then binds to 127.0.0.1,
# never to the machine's network interface.
os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")

from offroad.envs.presets import SMALL_WORLD

SMALL_KW = dict(world_config=SMALL_WORLD, goal_distance=(10.0, 15.0))


@pytest.fixture
def small_kw():
    return dict(SMALL_KW)


@pytest.fixture(autouse=True)
def _no_compile_helper(monkeypatch):
    """CLI runs in these tests compile in their own process, with no helper process
    competing for the machine's cores (``test_warmup.py`` tests the helper itself)."""
    monkeypatch.setenv("OFFROAD_PARALLEL_COMPILE", "0")


def fresh_python(script: str, *args: str, timeout: float = 900):
    """Run ``script`` with ``args`` in a fresh interpreter and check that it exits 0.

    Tests that train or load torch models run there: torch's lazy imports (torch._dynamo,
    on the first optimizer) must not meet the native libraries the suite's earlier tests
    loaded.
    """
    import subprocess
    import sys

    proc = subprocess.run(
        [sys.executable, "-c", script, *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc
