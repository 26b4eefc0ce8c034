"""Render episodes of a trained robot (and its person) to MP4 or GIF, from the envs' ``rgb_array`` frames."""
from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import imageio.v2 as imageio
import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm

from sb3_humanaware.common.files import atomic_path

FORMATS = (".mp4", ".gif")


def record(model: BaseAlgorithm, env: gym.Env, out: str | Path, episodes: int = 1, seed: int = 1000, fps: int = 10,
           deterministic: bool = False) -> Path:
    """Write ``episodes`` episodes (seeds ``seed``, …) of ``model`` in ``env`` as one video; 10 fps is real time
    (0.1 s per step). ``env``: its evaluation env, rendering ``rgb_array`` frames, e.g.
    ``runs.run_evaluation_env(folder, render_mode="rgb_array")`` (its person and frozen statistics)."""
    out = Path(out)
    if out.suffix not in FORMATS:
        raise ValueError(f"video file must end in one of {list(FORMATS)}, got {out.name!r}")
    frames: list[np.ndarray] = []
    for episode in range(episodes):
        observation, _ = env.reset(seed=seed + episode)
        frames.append(env.render())
        done = False
        while not done:
            action, _ = model.predict(observation, deterministic=deterministic)
            observation, _, terminated, truncated, _ = env.step(action)
            frames.append(env.render())
            done = terminated or truncated
    with atomic_path(out) as temporary:
        if out.suffix == ".gif":
            imageio.mimsave(temporary, frames, duration=1000 / fps, loop=0)
        else:
            imageio.mimsave(temporary, frames, fps=fps, macro_block_size=1)
    return out
