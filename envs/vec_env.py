"""Vector envs for few cores: threads, or a few worker processes, each stepping a batch.

stable-baselines3's ``SubprocVecEnv`` runs one process per env and ``DummyVecEnv`` steps
every env in the training process, in turn. On a 2-core machine neither fits 8 envs:
eight processes contend for two cores and pay a pipe round trip each per step, and one
process leaves a core idle while the envs step. :class:`BatchedSubprocVecEnv` runs
``n_workers`` processes (one per core by default), each a ``DummyVecEnv`` over its share
of the envs; the observations come back through shared memory, the rewards, flags and
infos through one pipe per worker. Its semantics are ``DummyVecEnv``'s (auto-reset,
``terminal_observation`` and ``TimeLimit.truncated`` in ``infos``, per-env seeds and
options at reset), so training is the same as with ``DummyVecEnv`` for the same envs.

:class:`InProcessVecEnv` keeps every env in the training process, as ``DummyVecEnv`` does,
without its deep copy of every info dict each step, and can step each core's share of the
envs on a thread of its own. Threads pay no process hop and no pickling: the physics
(``mj_step``), the Embree ray casts and the compiled mapping and crop kernels release the
GIL, so the shares overlap on the cores, while the Python between them does not. Each env
is stepped by one thread at a time and owns its state, so the results are those of
``DummyVecEnv``, bit for bit.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from multiprocessing import shared_memory
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

__all__ = ["BatchedSubprocVecEnv", "InProcessVecEnv", "split_evenly"]


def split_evenly(n: int, parts: int) -> list[range]:
    """``n`` indices in ``parts`` contiguous ranges whose lengths differ by at most one."""
    if not (n >= 1 and 1 <= parts <= n):
        raise ValueError(f"need 1 <= parts <= n, got n {n}, parts {parts}")
    base, extra = divmod(n, parts)
    out, lo = [], 0
    for i in range(parts):
        hi = lo + base + (1 if i < extra else 0)
        out.append(range(lo, hi))
        lo = hi
    return out


def _obs_layout(space: spaces.Space) -> dict[str | None, spaces.Box]:
    """The observation arrays of a Box or one-level Dict space, by key (None for a Box)."""
    if isinstance(space, spaces.Dict):
        return dict(space.spaces.items())
    return {None: space}


def _worker(remote, parent_remote, fns_wrapper) -> None:
    """Serve one ``DummyVecEnv`` over ``fns_wrapper.var`` (env factories) on ``remote``."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    parent_remote.close()
    vec = DummyVecEnv(fns_wrapper.var)
    remote.send((vec.observation_space, vec.action_space))
    blocks, views = [], {}

    def write(obs) -> None:
        for key, view in views.items():
            view[...] = obs if key is None else obs[key]

    try:
        while True:
            cmd, data = remote.recv()
            if cmd == "attach":
                for key, (name, shape, dtype, offset) in data.items():
                    block = shared_memory.SharedMemory(name=name)
                    blocks.append(block)
                    views[key] = np.ndarray(shape, dtype=dtype, buffer=block.buf, offset=offset)
                remote.send(None)
            elif cmd == "step":
                obs, rews, dones, infos = vec.step(data)
                write(obs)
                remote.send((rews, dones, infos, vec.reset_infos))
            elif cmd == "reset":
                seeds, options = data
                vec._seeds, vec._options = list(seeds), list(options)
                write(vec.reset())
                remote.send(vec.reset_infos)
            elif cmd == "get_attr":
                remote.send(vec.get_attr(data[0], data[1]))
            elif cmd == "set_attr":
                remote.send(vec.set_attr(data[0], data[1], data[2]))
            elif cmd == "env_method":
                name, args, kwargs, indices = data
                remote.send(vec.env_method(name, *args, indices=indices, **kwargs))
            elif cmd == "is_wrapped":
                remote.send(vec.env_is_wrapped(data[0], data[1]))
            elif cmd == "close":
                break
            else:
                raise NotImplementedError(f"BatchedSubprocVecEnv worker: no command {cmd!r}")
    except (EOFError, KeyboardInterrupt):
        pass
    finally:
        vec.close()
        views.clear()
        for block in blocks:
            block.close()
        remote.close()


def _base_vec_env():
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv

    return VecEnv


def _dummy_vec_env():
    from stable_baselines3.common.vec_env import DummyVecEnv

    return DummyVecEnv


class InProcessVecEnv(_dummy_vec_env()):
    """``DummyVecEnv`` without the deep copies, its envs stepped in turn (``n_threads``
    1) or on ``n_threads`` threads, a contiguous share each.

    Semantics are ``DummyVecEnv``'s (auto-reset, ``terminal_observation`` and
    ``TimeLimit.truncated`` in ``infos``, per-env seeds and options at reset), except that
    ``step_wait`` returns shallow copies of the envs' info dicts (``DummyVecEnv``
    deep-copies them, about 60 us per env step for this project's infos): an env must
    return a new info dict each step, as gymnasium envs do.

    Args:
        env_fns: One factory per env, called in order in this thread.
        n_threads: Threads, at most one per env (1: the envs step in turn in the calling
            thread; None: one per usable core).
    """

    def __init__(self, env_fns: Sequence[Callable[[], gym.Env]], n_threads: int | None = 1):
        if n_threads is None:
            from offroad.envs.train import usable_cores

            n_threads = usable_cores()
        if int(n_threads) < 1:  # before any env is made: nothing to close
            raise ValueError(f"n_threads must be >= 1, got {n_threads}")
        super().__init__(list(env_fns))
        self.shares = split_evenly(self.num_envs, min(int(n_threads), self.num_envs))
        n = len(self.shares)
        self._pool = ThreadPoolExecutor(n, thread_name_prefix="vec-env") if n > 1 else None

    def _each_share(self, work: Callable[[range], None]) -> None:
        """``work(share)`` for every share, on the pool; the first error is raised once
        every share has finished (no env is left mid-step)."""
        if self._pool is None:
            work(range(self.num_envs))
            return
        futures = [self._pool.submit(work, share) for share in self.shares]
        errors = [f.exception() for f in futures]
        for error in errors:
            if error is not None:
                raise error

    def _step_share(self, share: range) -> None:
        for i in share:
            obs, reward, terminated, truncated, info = self.envs[i].step(self.actions[i])
            self.buf_rews[i] = reward
            self.buf_dones[i] = terminated or truncated
            info["TimeLimit.truncated"] = truncated and not terminated
            if self.buf_dones[i]:
                info["terminal_observation"] = obs
                obs, self.reset_infos[i] = self.envs[i].reset()
            self.buf_infos[i] = info
            self._save_obs(i, obs)

    def _reset_share(self, share: range) -> None:
        for i in share:
            options = {"options": self._options[i]} if self._options[i] else {}
            obs, self.reset_infos[i] = self.envs[i].reset(seed=self._seeds[i], **options)
            self._save_obs(i, obs)

    def step_wait(self):
        self._each_share(self._step_share)
        infos = [dict(info) for info in self.buf_infos]
        return self._obs_from_buf(), np.copy(self.buf_rews), np.copy(self.buf_dones), infos

    def reset(self):
        self._each_share(self._reset_share)
        self._reset_seeds()
        self._reset_options()
        return self._obs_from_buf()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None
        super().close()


class BatchedSubprocVecEnv(_base_vec_env()):
    """``n_workers`` processes, each stepping a contiguous share of the envs in turn.

    Args:
        env_fns: One factory per env (picklable with cloudpickle).
        n_workers: Worker processes (default: one per core, at most one per env).
        start_method: ``multiprocessing`` start method (default ``forkserver`` where
            available, else ``spawn``, as ``SubprocVecEnv``).
    """

    def __init__(
        self,
        env_fns: Sequence[Callable[[], gym.Env]],
        n_workers: int | None = None,
        start_method: str | None = None,
    ) -> None:
        from stable_baselines3.common.vec_env.base_vec_env import CloudpickleWrapper

        n = len(env_fns)
        if n_workers is None:
            from offroad.envs.train import usable_cores

            n_workers = usable_cores()
        self.groups = split_evenly(n, min(int(n_workers), n))
        if start_method is None:
            start_method = "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"
        ctx = mp.get_context(start_method)
        self.waiting = self.closed = False
        self.remotes, self.processes, self._blocks = [], [], []
        for group in self.groups:
            remote, work_remote = ctx.Pipe()
            fns = CloudpickleWrapper([env_fns[i] for i in group])
            proc = ctx.Process(target=_worker, args=(work_remote, remote, fns), daemon=True)
            proc.start()
            work_remote.close()
            self.remotes.append(remote)
            self.processes.append(proc)
        try:
            observation_space, action_space = [r.recv() for r in self.remotes][0]
            super().__init__(n, observation_space, action_space)
            self._views: dict[str | None, np.ndarray] = {}
            attach: list[dict] = [{} for _ in self.groups]
            for key, box in _obs_layout(observation_space).items():
                shape, dtype = (n, *box.shape), np.dtype(box.dtype)
                size = max(int(np.prod(shape)) * dtype.itemsize, 1)
                block = shared_memory.SharedMemory(create=True, size=size)
                self._blocks.append(block)
                self._views[key] = np.ndarray(shape, dtype=dtype, buffer=block.buf)
                for w, group in enumerate(self.groups):
                    sub = (len(group), *box.shape)
                    offset = group.start * int(np.prod(box.shape)) * dtype.itemsize
                    attach[w][key] = (block.name, sub, dtype.str, offset)
            for remote, spec in zip(self.remotes, attach, strict=True):
                remote.send(("attach", spec))
            for remote in self.remotes:
                remote.recv()
        except BaseException:
            self.close()
            raise

    # ------------------------------------------------------------------ VecEnv API
    def _observations(self):
        """A copy of every env's observation (the shared arrays are rewritten each step)."""
        out = {key: view.copy() for key, view in self._views.items()}
        return out.get(None, out)

    def step_async(self, actions: np.ndarray) -> None:
        for remote, group in zip(self.remotes, self.groups, strict=True):
            remote.send(("step", actions[group.start : group.stop]))
        self.waiting = True

    def step_wait(self):
        results = [remote.recv() for remote in self.remotes]
        self.waiting = False
        rews = np.concatenate([r[0] for r in results])
        dones = np.concatenate([r[1] for r in results])
        infos = [info for r in results for info in r[2]]
        self.reset_infos = [info for r in results for info in r[3]]
        return self._observations(), rews, dones, infos

    def reset(self):
        for remote, group in zip(self.remotes, self.groups, strict=True):
            seeds = [self._seeds[i] for i in group]
            options = [self._options[i] for i in group]
            remote.send(("reset", (seeds, options)))
        self.reset_infos = [info for remote in self.remotes for info in remote.recv()]
        self._reset_seeds()
        self._reset_options()
        return self._observations()

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        if self.waiting:
            for remote in self.remotes:
                remote.recv()
        for remote in self.remotes:
            with contextlib.suppress(BrokenPipeError, OSError):
                remote.send(("close", None))
        for proc in self.processes:
            proc.join(timeout=30)
            if proc.is_alive():
                proc.terminate()
        for remote in self.remotes:
            remote.close()
        self._views = {}
        for block in self._blocks:
            block.close()
            block.unlink()
        self._blocks = []

    def _by_worker(self, indices) -> list[tuple[int, list[int]]]:
        """``(worker, local indices)`` for global env indices, in worker order."""
        wanted = set(self._get_indices(indices))
        out = []
        for w, group in enumerate(self.groups):
            local = [i - group.start for i in group if i in wanted]
            if local:
                out.append((w, local))
        return out

    def _call(self, cmd: str, make, indices) -> list[Any]:
        targets = self._by_worker(indices)
        for w, local in targets:
            self.remotes[w].send((cmd, make(local)))
        results = []
        for w, _ in targets:
            got = self.remotes[w].recv()
            results.extend(got if isinstance(got, list) else [])
        return results

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return self._call("get_attr", lambda local: (attr_name, local), indices)

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        self._call("set_attr", lambda local: (attr_name, value, local), indices)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs):
        return self._call(
            "env_method", lambda local: (method_name, method_args, method_kwargs, local), indices
        )

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return self._call("is_wrapped", lambda local: (wrapper_class, local), indices)
