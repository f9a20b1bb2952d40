"""Shared fixtures of the simulator tests (small worlds: :mod:`offroad.sim.presets`)."""

from __future__ import annotations

import pytest

from offroad.sim.config import WorldConfig


@pytest.fixture(scope="session")
def default_world():
    from offroad.sim.world import World

    return World(WorldConfig())
