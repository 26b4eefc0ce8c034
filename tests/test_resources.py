"""Long-lived use: memory across make/reset/close cycles, SubprocVecEnv workers."""
from __future__ import annotations

import gc

import gymnasium as gym
import numpy as np
import psutil
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv


def _rss_mb() -> float:
    return psutil.Process().memory_info().rss / 2**20


def test_make_reset_close_cycles_do_not_grow_memory():
    def cycle():
        env = gym.make("humanaware/FeedingSawyer-v0")
        env.reset(seed=0)
        env.close()

    for _ in range(20):  # warm-up: caches, allocator pools
        cycle()
    gc.collect()
    before = _rss_mb()
    for _ in range(200):
        cycle()
    gc.collect()
    assert _rss_mb() - before < 8.0


def test_plain_ids_resolve_in_subprocess_workers():
    """SB3 starts workers with forkserver; the id must resolve there too, and match DummyVecEnv."""
    sub = make_vec_env("humanaware/FeedingSawyer-v0", n_envs=2, seed=3, vec_env_cls=SubprocVecEnv)
    dummy = make_vec_env("humanaware/FeedingSawyer-v0", n_envs=2, seed=3, vec_env_cls=DummyVecEnv)
    obs_sub, obs_dummy = sub.reset(), dummy.reset()
    np.testing.assert_array_equal(obs_sub["robot"], obs_dummy["robot"])
    action = [{"robot": np.full(7, 0.5, np.float32), "human": np.zeros(4, np.float32)}] * 2
    sub.step_async(action)
    dummy.step_async(action)
    (o1, r1, _, _), (o2, r2, _, _) = sub.step_wait(), dummy.step_wait()
    np.testing.assert_array_equal(o1["robot"], o2["robot"])
    np.testing.assert_allclose(r1, r2, rtol=1e-6)  # DummyVecEnv stores rewards as float32
    sub.close()
    dummy.close()
