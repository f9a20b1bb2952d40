"""Shared fixtures of the simulator tests (small worlds: :mod:`sim.presets`)."""

from __future__ import annotations

import pytest

from sim.config import WorldConfig


@pytest.fixture(scope="session")
def default_world():
    from sim.world import World

    return World(WorldConfig())
