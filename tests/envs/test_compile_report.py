"""The first run says that it compiles, and how far it has got."""

from __future__ import annotations

import importlib
import sys

from offroad.envs.compile_report import compile_report, is_cached, kernel_dispatchers

KERNELS = """
from numba import njit


@njit(cache=True)
def twice(x):
    return 2 * x


@njit(cache=True, inline="always")
def _inlined(x):
    return x + 1
"""


def test_known_kernels_are_found():
    modules = {d.__module__ for d in kernel_dispatchers()}
    assert {"offroad.mapping.costmap", "offroad.planning.astar", "offroad.sim.lidar"} <= modules


def test_first_run_announces_and_counts_then_stays_quiet(tmp_path, monkeypatch):
    pkg = tmp_path / "toykernels"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "k.py").write_text(KERNELS)
    monkeypatch.syspath_prepend(str(tmp_path))
    importlib.invalidate_caches()
    lines: list[str] = []
    first: list[int] = []
    with compile_report(
        lines.append,
        interval=0.01,
        packages=("toykernels",),
        on_first_compile=lambda: first.append(len(lines)),
    ):
        mod = importlib.import_module("toykernels.k")
        assert lines == []  # nothing has compiled yet: nothing to say
        assert mod.twice(3) == 6
    assert lines[0].startswith("compiling numba kernels (first run only: 1 not cached yet")
    assert first == [1]  # called once, right after the announcement
    assert lines[-1].startswith("compiled 1 kernels")
    (dispatcher,) = kernel_dispatchers(("toykernels",))
    assert is_cached(dispatcher)
    # a later process finds it cached: nothing to say
    for name in [m for m in sys.modules if m.startswith("toykernels")]:
        del sys.modules[name]
    quiet: list[str] = []
    with compile_report(quiet.append, packages=("toykernels",), on_first_compile=first.append):
        assert importlib.import_module("toykernels.k").twice(4) == 8
    assert quiet == []
    assert first == [1]


def test_only_watched_packages_are_reported():
    from numba import njit

    lines: list[str] = []
    with compile_report(lines.append, packages=("toykernels_elsewhere",)):
        assert njit(lambda x: x + 1)(1) == 2  # compiles, but is not ours
    assert lines == []


def test_a_known_cold_cache_is_announced_at_once():
    lines: list[str] = []
    calls: list[int] = []
    with compile_report(lines.append, on_first_compile=lambda: calls.append(1), announce=True):
        assert lines and lines[0].startswith("compiling numba kernels (first run only")
        assert calls == [1]
    assert calls == [1]
    assert len(lines) == 1  # nothing compiled: no summary


def test_the_reported_time_is_time_spent_compiling_not_the_span(tmp_path, monkeypatch):
    import re
    import time

    pkg = tmp_path / "toylate"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "k.py").write_text(KERNELS.replace("cache=True", "cache=False"))
    monkeypatch.syspath_prepend(str(tmp_path))
    importlib.invalidate_caches()
    lines: list[str] = []
    with compile_report(lines.append, packages=("toylate",)):
        mod = importlib.import_module("toylate.k")
        assert mod.twice(3) == 6
        time.sleep(2.0)  # the run goes on; a second signature compiles much later
        assert mod.twice(1.5) == 3.0
    seconds = float(re.match(r"compiled 2 kernels in (\d+) s", lines[-1]).group(1))
    assert seconds < 2.0
