"""Drivers for the runner's tests, loaded as ``py:sweep_drivers:NAME`` (this folder is
on ``sys.path`` under pytest, and Ray's workers inherit the driver's ``sys.path``)."""

from __future__ import annotations

import time

import numpy as np


class _Sleepy:
    status = None

    def reset(self):
        pass

    def act(self, obs, info):
        time.sleep(60.0)  # a hung run
        return np.zeros(2, dtype=np.float32)


def sleepy(env, seed):
    return _Sleepy()


def broken(env, seed):
    raise RuntimeError("this driver does not build")


class _Crashing:
    """Drives straight ahead, then raises at its third action (a job that dies
    mid-sequence)."""

    status = None

    def __init__(self):
        self.n = 0

    def reset(self):
        self.n = 0

    def act(self, obs, info):
        self.n += 1
        if self.n >= 3:
            raise RuntimeError("driver crashed mid-sequence")
        return np.array([0.5, 0.0], dtype=np.float32)


def crashing(env, seed):
    return _Crashing()
