"""The paper's per-episode metrics of the training episodes, in TensorBoard and in ``episodes.csv``."""
from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import TensorBoardOutputFormat

from sb3_humanaware.common.human_in_the_loop import EPISODE_METRIC_KEYS

#: Every training episode's metrics, one row each, beside the TensorBoard events (:class:`EpisodeMetrics`).
EPISODES_CSV = "episodes.csv"


class EpisodeMetrics(BaseCallback):
    """Log the paper's per-episode metrics of the training episodes (means per log interval), and keep every
    episode's row in ``episodes.csv`` beside the TensorBoard events (when the model logs to TensorBoard).

    Reads the ``episode_*`` keys that :class:`~sb3_humanaware.common.human_in_the_loop.HumanInTheLoop` puts into the
    last step's ``info`` and records ``metrics/human_reward``, ``metrics/task_reward``,
    ``metrics/penalty_<feature>`` (weighted with the person's true weights) and ``metrics/success``.
    The CSV, as SB3's Monitor files: a ``#{"start_timesteps": N}`` line per training start, a header, then
    ``timesteps`` (the model's step counter at the episode's end) and those metrics per episode;
    :func:`~sb3_humanaware.experiments.runs.training_episodes` reads a run's rows over all its (resumed) starts.
    """

    def __init__(self, verbose: int = 0) -> None:
        super().__init__(verbose)
        self._rows: Any = None

    def _on_training_start(self) -> None:
        if any(isinstance(output, TensorBoardOutputFormat) for output in self.logger.output_formats):
            path = Path(self.logger.get_dir()) / EPISODES_CSV
            self._rows = path.open("a", newline="", buffering=1)  # a line per episode, flushed as it ends
            self._rows.write("#" + json.dumps({"start_timesteps": self.num_timesteps}) + "\n")  # as SB3's Monitor
            self._writer = csv.writer(self._rows)
            self._writer.writerow(("timesteps", *(key.removeprefix("episode_") for key in EPISODE_METRIC_KEYS)))

    def _on_step(self) -> bool:
        for info in self.locals["infos"]:
            metrics = {key: value for key, value in info.items() if key.startswith("episode_") and isinstance(value, float)}
            for key, value in metrics.items():
                self.logger.record_mean("metrics/" + key.removeprefix("episode_"), value)
            if metrics and self._rows is not None:
                self._writer.writerow((self.num_timesteps, *(repr(metrics.get(key, float("nan"))) for key in EPISODE_METRIC_KEYS)))
        return True

    def _on_training_end(self) -> None:
        if self._rows is not None:
            self._rows.close()
            self._rows = None
