"""Checkpoints that survive interruption: the robot, the person and the normalisation statistics, at one step count.

:class:`RunCheckpoint` (added by :mod:`sb3_humanaware.experiments.zoo` in place of rl_zoo3's ``CheckpointCallback``) saves
a checkpoint every ``save_freq`` steps at a rollout boundary, and when the process receives SIGINT (Ctrl-C)
or SIGTERM: it then saves at the current step and stops training, and the zoo raises
:class:`TrainingInterrupted` instead of saving a final model (a signal at the budget's last step lets the run
finish first). A second Ctrl-C stops at once.

A checkpoint is one folder, written under a temporary name and renamed, so it appears whole or not at all
(rl_zoo3's layout, so that ``-i <folder>/model.zip`` resumes it with its VecNormalize statistics)::

    <directory>/<steps>/
        model.zip                    the algorithm's SB3 save (HumanAwarePPO: also its predictor, its
                                     preference posterior and evidence, and its co-trained person)
        human.zip                    the person of a ``HumanCoTraining`` callback (PPO / TD3 baselines)
        <env-name>/vecnormalize.pkl  VecNormalize statistics, when the env has them
        checkpoint.json              steps and files (written last)

:func:`latest_checkpoint` picks the checkpoint with the most steps whose files can be read, warning about
and skipping unreadable ones.
"""
from __future__ import annotations

import json
import signal
import threading
import warnings
import zipfile
from collections.abc import Iterable, Sequence
from pathlib import Path
from types import FrameType
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

from sb3_humanaware.common.files import atomic_directory
from sb3_humanaware.common.normalization import load_statistics

MANIFEST = "checkpoint.json"
MODEL = "model.zip"
HUMAN = "human.zip"
SIGNALS = (signal.SIGINT, signal.SIGTERM)


class CheckpointWarning(UserWarning):
    """A checkpoint that cannot be read and is skipped."""


class TrainingInterrupted(Exception):
    """Training stopped on a signal; ``checkpoint`` holds its state at ``steps`` (None: the signal came at the
    budget's last step, so the run finished and saved its final model)."""

    def __init__(self, signum: int, steps: int, checkpoint: Path | None) -> None:
        self.signum, self.steps, self.checkpoint = signum, steps, checkpoint
        name = signal.Signals(signum).name
        if checkpoint is None:
            super().__init__(f"stopped by {name} at {steps} steps, with the budget reached: the final model is saved")
        else:
            super().__init__(f"stopped by {name} at {steps} steps; checkpoint saved in {checkpoint}; "
                             "run the same command again to resume")


class RunCheckpoint(BaseCallback):
    """Save a checkpoint every ``save_freq`` steps (at the next rollout start) and on SIGINT / SIGTERM.

    :param directory: the folder that holds the checkpoint folders.
    :param save_freq: steps between checkpoints (0: only on a signal).
    :param env_name: rl_zoo3's folder name of the env id, under which its VecNormalize statistics go.
    :param humans: ``HumanCoTraining`` callbacks whose person is saved with the robot (their ``save(path)``).
    """

    def __init__(self, directory: str | Path, save_freq: int, env_name: str = "env", humans: Sequence[Any] = (),
                 verbose: int = 1) -> None:
        super().__init__(verbose)
        self.directory, self.save_freq, self.env_name = Path(directory), save_freq, env_name
        self.humans = tuple(humans)
        self.signum: int | None = None
        self.saved: Path | None = None
        self.last_saved = 0
        self._previous: dict[int, Any] = {}

    def _init_callback(self) -> None:
        self.last_saved = self.model.num_timesteps

    def _on_training_start(self) -> None:
        if threading.current_thread() is threading.main_thread():
            self._previous = {signum: signal.signal(signum, self._on_signal) for signum in SIGNALS}

    def _on_signal(self, signum: int, frame: FrameType | None) -> None:
        if self.signum is not None and signum == signal.SIGINT:
            raise KeyboardInterrupt  # a second Ctrl-C: stop now, the last checkpoint stays
        self.signum = signum

    def _on_rollout_start(self) -> None:
        if self.save_freq > 0 and self.model.num_timesteps - self.last_saved >= self.save_freq:
            self.save()

    def _on_step(self) -> bool:
        if self.signum is None or self.model.num_timesteps >= self.model._total_timesteps:
            return True  # (at the budget's last step the run finishes and saves its final model instead)
        self.saved = self.save()
        return False

    def _on_training_end(self) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        self._previous = {}

    def save(self) -> Path:
        """Save the checkpoint at the model's current step count; return its folder."""
        steps = self.model.num_timesteps
        path = self.directory / str(steps)
        if not (path / MANIFEST).is_file():
            with atomic_directory(path) as temporary:
                self.model.save(temporary / MODEL)
                files = [MODEL]
                for human in self.humans:
                    human.save(temporary / HUMAN)
                    files.append(HUMAN)
                normalize = self.model.get_vec_normalize_env()
                if normalize is not None:
                    (temporary / self.env_name).mkdir()
                    normalize.save(str(temporary / self.env_name / "vecnormalize.pkl"))
                    files.append(f"{self.env_name}/vecnormalize.pkl")
                (temporary / MANIFEST).write_text(json.dumps({"steps": steps, "files": files}))
        self.last_saved = steps
        if self.verbose:
            print(f"checkpoint at {steps} steps: {path}")
        return path


def saved_steps(model_zip: Path) -> int:
    """The step counter stored in an SB3 model zip (raises for a file that is not a readable model)."""
    with zipfile.ZipFile(model_zip) as archive:
        bad = archive.testzip()
        if bad is not None:
            raise zipfile.BadZipFile(f"corrupt member {bad}")
        return int(json.loads(archive.read("data"))["num_timesteps"])


def read_checkpoint(path: Path) -> int:
    """The steps of a checkpoint folder, every file read whole first; raises (OSError, ValueError, KeyError, BadZipFile)
    if any is unreadable."""
    manifest = json.loads((path / MANIFEST).read_text())
    for name in manifest["files"]:
        if name.endswith(".zip"):
            saved_steps(path / name)  # a readable SB3 zip
        elif name.endswith(".pkl"):
            load_statistics(path / name)  # readable VecNormalize statistics
        elif not (path / name).is_file():
            raise FileNotFoundError(path / name)
    steps = saved_steps(path / MODEL)
    if steps != manifest["steps"]:
        raise ValueError(f"model.zip holds {steps} steps, the manifest {manifest['steps']}")
    return steps


def latest_checkpoint(folders: Iterable[Path]) -> tuple[Path, int] | None:
    """The readable checkpoint with the most steps among ``folders`` (checkpoint folders): (folder, steps).
    Unreadable ones are skipped with a :class:`CheckpointWarning`."""
    candidates = sorted((int(p.name), p) for p in folders if p.name.isdigit())
    for steps, path in reversed(candidates):
        try:
            return path, read_checkpoint(path)
        except (OSError, ValueError, KeyError, zipfile.BadZipFile) as error:
            warnings.warn(f"skipping the unreadable checkpoint {path} ({type(error).__name__}: {error}); "
                          "trying the previous one", CheckpointWarning, stacklevel=2)
    return None
