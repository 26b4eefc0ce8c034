"""rl-zoo entry point: ``python -m sb3_humanaware.zoo train|enjoy [rl_zoo3 arguments]``.

rl_zoo3's ``--algo`` accepts only keys of ``rl_zoo3.ALGOS``; this module adds ours
(:data:`~sb3_humanaware.configs.ZOO_ALGORITHMS`: ``humanaware_ppo``, ``ppo_coopt``) and hands over to
rl_zoo3's own ``train()`` / ``enjoy()``, so everything else is the zoo's (ExperimentManager, logs,
checkpoints, evaluation, ``enjoy``). It also

- adds ``--gym-packages humanaware_envs`` (the env ids) and, for ``train`` without ``--conf-file``, the
  packaged hyperparameter file of the algorithm; a given or packaged file is checked first with
  :func:`~sb3_humanaware.configs.load_entry` (safe YAML, unknown keys and bad values named);
- for our algorithms, unless given: ``--num-threads 1`` (small networks train faster on one torch thread) and,
  for an entry with ``n_envs`` > 1, ``--vec-env subproc`` (the envs step in parallel, one worker per core);
- continues the step counter when resuming with ``-i checkpoint.zip`` (rl_zoo3 would restart it at 0,
  which would also restart HumanAwarePPO's schedule): ``-n`` is then the number of *further* steps.

The zoo applies ``env_wrapper`` outside its Monitor, so the Monitor records the task reward; the
paper's metrics reach TensorBoard through the ``EpisodeMetrics`` callback (``metrics/*``).
"""
from __future__ import annotations

import argparse
import importlib
import sys
import warnings
from typing import Any

import rl_zoo3
import rl_zoo3.train
from rl_zoo3.exp_manager import ExperimentManager
from stable_baselines3.common.base_class import BaseAlgorithm

from sb3_humanaware.configs import ZOO_ALGORITHMS, check_env_id, default_config, load_entry

COMMANDS = ("train", "enjoy")


class ResumingExperimentManager(ExperimentManager):
    """rl_zoo3's ExperimentManager that keeps a resumed model's step counter (``reset_num_timesteps=False``)."""

    def learn(self, model: BaseAlgorithm) -> None:
        if not self.continue_training:
            return super().learn(model)
        kwargs: dict[str, Any] = {"reset_num_timesteps": False}
        if self.log_interval > -1:
            kwargs["log_interval"] = self.log_interval
        if self.callbacks:
            kwargs["callback"] = self.callbacks
        try:
            model.learn(self.n_timesteps, **kwargs)
        except KeyboardInterrupt:  # as the zoo: save what was learnt
            pass


def register_algorithms() -> None:
    """Make our algorithm keys known to rl_zoo3 (idempotent)."""
    rl_zoo3.ALGOS.update(ZOO_ALGORITHMS)


def prepare_arguments(command: str, arguments: list[str]) -> list[str]:
    """The rl_zoo3 arguments with our defaults added; checks the hyperparameter file for ``train``."""
    if command not in COMMANDS:
        raise SystemExit(f"unknown command {command!r}; use one of {list(COMMANDS)}")
    arguments = list(arguments)
    if "--gym-packages" not in arguments:
        arguments += ["--gym-packages", "humanaware_envs"]
    if command == "train":
        known, _ = _train_parser().parse_known_args(arguments)
        if known.algo is None or known.env is None:
            raise SystemExit("train needs --algo and --env")
        if known.algo not in ZOO_ALGORITHMS:
            return arguments  # one of rl_zoo3's own algorithms: its own file and checks
        check_env_id(known.env)
        if known.conf_file is None:
            arguments += ["--conf-file", str(default_config(known.algo))]
        entry = load_entry(known.algo, known.env, known.conf_file)
        if known.num_threads is None:
            arguments += ["--num-threads", "1"]
        n_envs = next((int(item.partition(":")[2]) for item in known.hyperparams if item.startswith("n_envs:")),
                      entry.get("n_envs", 1))
        if known.vec_env is None and n_envs > 1:
            arguments += ["--vec-env", "subproc"]
    return arguments


def _train_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument("--algo")
    parser.add_argument("--env")
    parser.add_argument("-conf", "--conf-file", dest="conf_file")
    parser.add_argument("--num-threads", dest="num_threads")
    parser.add_argument("--vec-env", dest="vec_env")
    parser.add_argument("-params", "--hyperparams", dest="hyperparams", nargs="+", default=[])
    return parser


def main(argv: list[str] | None = None) -> None:
    """Run rl_zoo3's ``train`` or ``enjoy`` with our algorithms registered."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv:
        raise SystemExit(f"usage: python -m sb3_humanaware.zoo {{{'|'.join(COMMANDS)}}} [rl_zoo3 arguments]")
    command, arguments = argv[0], prepare_arguments(argv[0], argv[1:])
    register_algorithms()
    rl_zoo3.train.ExperimentManager = ResumingExperimentManager
    warnings.filterwarnings("ignore", message="HumanInTheLoop wraps a Monitor")  # the zoo's order, see above
    sys.argv = [f"sb3_humanaware.zoo {command}", *arguments]
    if command == "train":
        rl_zoo3.train.train()
    else:
        importlib.import_module("rl_zoo3.enjoy").enjoy()  # imported late: it needs requests (the zoo extra)


if __name__ == "__main__":
    main()
