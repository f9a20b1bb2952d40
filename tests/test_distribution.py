"""The distribution: one import name, ``offroad``, and the layering rule, held by tests.

The packages live in the repository's top-level folders (``sim/``, ``mapping/``, ...) and
install as ``offroad.sim``, ``offroad.mapping``, ...: nothing else may land in
site-packages, and a user's own ``envs/`` or ``sim/`` folder must not shadow ours.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import venv
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("sim", "mapping", "planning", "envs", "assets")


def _source_copy(dst: Path) -> Path:
    """The files a build reads, copied so that the build leaves the checkout untouched."""
    src = dst / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, src / name)
    for pkg in PACKAGES:
        shutil.copytree(ROOT / pkg, src / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    return src


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("wheel")
    src = _source_copy(tmp)
    out = tmp / "dist"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q"]
        + ["-w", str(out), str(src)],
        check=True,
        capture_output=True,
    )
    (whl,) = out.glob("offroad_testbed-*.whl")
    return whl


def test_wheel_holds_only_the_offroad_namespace(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    top = {n.split("/", 1)[0] for n in names}
    dist_info = {t for t in top if t.endswith(".dist-info")}
    assert len(dist_info) == 1
    assert top - dist_info == {"offroad"}
    # an implicit namespace package: no offroad/__init__.py of ours to clash with
    assert "offroad/__init__.py" not in names
    for pkg in PACKAGES:
        assert f"offroad/{pkg}/__init__.py" in names
    # package data travels with it
    assert "offroad/assets/husky.xml" in names
    assert "offroad/assets/world.yaml" in names  # the example world the README points to
    assert "offroad/assets/scenarios/bush_corridor.yaml" in names
    entry = zipfile.ZipFile(wheel).read(next(iter(dist_info)) + "/entry_points.txt").decode()
    assert "offroad = offroad.envs.cli:main" in entry


_PROBE = r"""
import json, sys
import gymnasium as gym
import offroad.envs
from offroad.envs.presets import SMALL_WORLD
kw = dict(world_config=SMALL_WORLD, goal_distance=(10.0, 15.0), observation_mode="ground_truth")
env = gym.make("offroad.envs:OffRoadNav-v0", **kw)
obs, info = env.reset(seed=0)
env.close()
print(json.dumps({
    "envs": offroad.envs.__file__,
    "sim": sys.modules["offroad.sim"].__file__,
    "theirs": [m for m in ("envs", "sim") if m in sys.modules],
    "grid": list(obs["grid"].shape),
}))
"""


@pytest.mark.slow
def test_installed_package_ignores_a_users_own_envs_and_sim_folders(wheel, tmp_path):
    """A regular install into a venv (reusing this interpreter's site-packages for the
    dependencies), run from a working directory that has its own ``envs/`` and ``sim/``."""
    env_dir = tmp_path / "venv"
    venv.EnvBuilder(system_site_packages=True, with_pip=False).create(env_dir)
    target = subprocess.run(
        [
            str(env_dir / "bin" / "python"),
            "-c",
            "import sysconfig; print(sysconfig.get_path('purelib'))",
        ],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", target, str(wheel)],
        check=True,
        capture_output=True,
    )
    work = tmp_path / "project"
    for own in ("envs", "sim"):
        (work / own).mkdir(parents=True)
        (work / own / "__init__.py").write_text(f"raise ImportError('the user\\'s own {own}')\n")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["MUJOCO_GL"] = "egl"
    out = subprocess.run(
        [str(env_dir / "bin" / "python"), "-c", _PROBE],
        cwd=work,
        env=env,
        check=True,
        capture_output=True,
        text=True,
    )
    probe = json.loads(out.stdout.strip().splitlines()[-1])
    assert probe["envs"].startswith(target), probe["envs"]
    assert probe["sim"].startswith(target), probe["sim"]
    assert probe["theirs"] == []
    assert probe["grid"] == [4, 64, 64]


@pytest.mark.parametrize("package", ["offroad.mapping", "offroad.planning"])
def test_array_packages_never_load_the_simulator(package):
    """Importing the array-only packages (and every module in them) pulls in neither
    MuJoCo nor the simulator package: the layering rule, checked by a fresh interpreter."""
    pkg_dir = ROOT / package.split(".")[1]
    modules = [package] + [f"{package}.{p.stem}" for p in sorted(pkg_dir.glob("*.py"))]
    code = (
        "import importlib, json, sys\n"
        f"for m in {modules!r}: importlib.import_module(m)\n"
        "print(json.dumps(sorted(m for m in sys.modules"
        " if m == 'mujoco' or m.startswith(('mujoco.', 'offroad.sim', 'offroad.envs')))))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], check=True, capture_output=True, text=True
    ).stdout
    assert json.loads(out.strip().splitlines()[-1]) == []
