"""Render episodes of a trained robot (and its person) to MP4 or GIF, from the envs' ``rgb_array`` frames."""
from __future__ import annotations

from pathlib import Path

import imageio.v2 as imageio
import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecNormalize

from sb3_humanaware.evaluation import evaluation_env
from sb3_humanaware.files import atomic_path
from sb3_humanaware.human import HumanPolicy

FORMATS = (".mp4", ".gif")


def record(model: BaseAlgorithm, env_id: str, setting: str, human: str | HumanPolicy, out: str | Path,
           episodes: int = 1, seed: int = 1000, fps: int = 10, deterministic: bool = False,
           statistics: VecNormalize | None = None) -> Path:
    """Write ``episodes`` episodes (seeds ``seed``, …) as one video; 10 fps is real time (0.1 s per step).
    ``statistics``: the model's VecNormalize statistics, if it was trained with them."""
    out = Path(out)
    if out.suffix not in FORMATS:
        raise ValueError(f"video file must end in one of {list(FORMATS)}, got {out.name!r}")
    env = evaluation_env(env_id, setting, model, human, statistics, render_mode="rgb_array")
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
    env.close()
    with atomic_path(out) as temporary:
        if out.suffix == ".gif":
            imageio.mimsave(temporary, frames, duration=1000 / fps, loop=0)
        else:
            imageio.mimsave(temporary, frames, fps=fps, macro_block_size=1)
    return out
