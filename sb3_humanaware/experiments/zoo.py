"""rl-zoo entry point: ``python -m sb3_humanaware.experiments.zoo train|enjoy [rl_zoo3 arguments]``.

rl_zoo3's ``--algo`` accepts only keys of ``rl_zoo3.ALGOS``; this module adds ours
(:data:`~sb3_humanaware.experiments.configs.ZOO_ALGORITHMS`: ``humanaware_ppo``, ``ppo_coopt``) and hands over to
rl_zoo3's own ``train()`` / ``enjoy()``, so everything else is the zoo's (ExperimentManager, logs,
evaluation, ``enjoy``). It also

- adds ``--gym-packages humanaware_envs`` (the env ids), ``-f runs/zoo`` (:data:`LOG_FOLDER`, in place of the
  zoo's ``logs``) and, for ``train`` without ``--conf-file``, the
  packaged hyperparameter file of the algorithm; a given or packaged file is checked first with
  :func:`~sb3_humanaware.experiments.configs.load_entry` (safe YAML, unknown keys and bad values named);
- for our algorithms, unless given: ``--num-threads 1`` (small networks train faster on one torch thread) and,
  for an entry with ``n_envs`` > 1, ``--vec-env subproc`` (the envs step in parallel, one worker per core);
- evaluates nothing: ``-params`` / ``--env-kwargs`` values are read as literals
  (:func:`~sb3_humanaware.experiments.configs.parse_value`, where rl_zoo3 ``eval()``s them), and the expression strings of
  a file (``policy_kwargs: "dict(...)"``) are built by :func:`~sb3_humanaware.experiments.configs.build_entry` before the
  zoo sees them; bad values end in one line naming them (also those the model's constructor refuses);
- checkpoints with :class:`~sb3_humanaware.experiments.checkpoints.RunCheckpoint` instead of the zoo's
  ``CheckpointCallback`` (every ``--save-freq`` steps and on SIGINT / SIGTERM: the robot, the person and the
  VecNormalize statistics together, in ``<log folder>/<algo>/<env>_<i>/checkpoints/<steps>/``); an interrupted
  run saves no final model and exits with 128 + the signal number;
- continues the step counter when resuming with ``-i checkpoint.zip`` (rl_zoo3 would restart it at 0,
  which would also restart HumanAwarePPO's schedule): ``-n`` is then the number of *further* steps;
- writes the final model and its VecNormalize statistics atomically; ``normalize`` on our envs scales the robot's
  own observation only (:class:`~sb3_humanaware.common.normalization.RobotVecNormalize`).

The zoo applies ``env_wrapper`` outside its Monitor, so the Monitor records the task reward; the
paper's metrics reach TensorBoard through the ``EpisodeMetrics`` callback (``metrics/*``).
"""
from __future__ import annotations

import argparse
import importlib
import os
import re
import sys
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import rl_zoo3
import rl_zoo3.train
from rl_zoo3.exp_manager import ExperimentManager
from rl_zoo3.utils import StoreDict
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import CheckpointCallback
from stable_baselines3.common.vec_env import VecEnv

from sb3_humanaware.common.co_training import HumanCoTraining
from sb3_humanaware.common.files import save_atomically
from sb3_humanaware.common.human_in_the_loop import WORKERS_OUTLIVE_SIGTERM
from sb3_humanaware.common.normalization import STATISTICS, RobotVecNormalize
from sb3_humanaware.experiments.checkpoints import RunCheckpoint, TrainingInterrupted
from sb3_humanaware.experiments.configs import (
    GROUPS,
    PRESETS,
    ZOO_ALGORITHMS,
    ConfigError,
    build_entry,
    check_env_id,
    config_path,
    default_config,
    load_entry,
    merge_params,
    parse_pairs,
    validate_entry,
)

COMMANDS = ("train", "enjoy")
#: Default ``-f`` of both commands (rl_zoo3's is ``logs`` in the working directory): under the CLI's runs root.
LOG_FOLDER = "runs/zoo"
USAGE = f"usage: python -m sb3_humanaware.experiments.zoo {{{'|'.join(COMMANDS)}}} [rl_zoo3 arguments]"
HELP = f"""{USAGE}

rl_zoo3's train and enjoy with this package's algorithms ({', '.join(ZOO_ALGORITHMS)}) and env ids registered.
  train  --algo ALGO --env ID [...]   default hyperparameters: the packaged zoo_configs/<algo>.yml;
         checkpoints (robot, person, VecNormalize) every --save-freq steps and on SIGINT/SIGTERM;
         -i <checkpoint>/model.zip resumes with the step counter continued (-n: further steps)
  enjoy  --algo ALGO --env ID [...]
-f (the log folder) defaults to {LOG_FOLDER} for both.
-params and --env-kwargs values are Python literals or bare words; nothing is evaluated.
All arguments: python -m sb3_humanaware.experiments.zoo train --help (rl_zoo3's own list)."""


class LiteralDict(StoreDict):
    """rl_zoo3's ``key:value`` argparse action with the values read by :func:`~sb3_humanaware.experiments.configs.parse_value`
    (literals or bare words) instead of ``eval``."""

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any,
                 option_string: str | None = None) -> None:
        try:
            setattr(namespace, self.dest, parse_pairs(values, option_string or self.dest))
        except ConfigError as error:
            raise argparse.ArgumentError(self, str(error)) from None


class ResumingExperimentManager(ExperimentManager):
    """rl_zoo3's ExperimentManager with safe hyperparameters, our checkpoints, and a resumed step counter."""

    checkpoint: RunCheckpoint | None = None

    def setup_experiment(self) -> Any:
        try:
            return super().setup_experiment()
        except ConfigError:
            raise
        except (ValueError, AssertionError) as error:  # the constructor refused a combination of values
            raise ConfigError(f"{self.algo} cannot be built with these hyperparameters: {error}") from None

    def read_hyperparameters(self) -> tuple[dict[str, Any], dict[str, Any]]:
        """rl_zoo3's reading, with ``-params group.option:value`` merged into the file's group (rl_zoo3 would replace
        the whole group)."""
        custom = self.custom_hyperparams or {}
        if self.algo in ZOO_ALGORITHMS and any(key in GROUPS and isinstance(value, dict) for key, value in custom.items()):
            self.custom_hyperparams = merge_params(
                {key: value for key, value in load_entry(self.algo, self.env_name.gym_id, self.config).items()
                 if key in GROUPS}, custom)
        return super().read_hyperparameters()

    def _preprocess_hyperparams(self, hyperparams: dict[str, Any]) -> Any:
        where = f"{self.config} [{self.env_name.gym_id}]"
        if self.algo in ZOO_ALGORITHMS:
            validate_entry(self.algo, hyperparams, where=where)
        return super()._preprocess_hyperparams(build_entry(hyperparams, where=where))

    def _maybe_normalize(self, env: VecEnv, eval_env: bool) -> VecEnv:
        """rl_zoo3's normalisation, with :class:`~sb3_humanaware.common.normalization.RobotVecNormalize` for new
        statistics on our envs (a resumed run loads its saved ones, of whichever class, as the zoo does)."""
        saved = os.path.join(os.path.dirname(self.trained_agent), self.env_name, STATISTICS)
        if not self.normalize or os.path.exists(saved) or not env.has_attr("layout"):
            return super()._maybe_normalize(env, eval_env)
        kwargs = {**self.normalize_kwargs, **({"norm_reward": False, "training": False} if eval_env else {})}
        return RobotVecNormalize(env, **kwargs)

    def create_callbacks(self) -> None:
        save_freq, self.save_freq = self.save_freq, 0
        super().create_callbacks()
        self.save_freq = save_freq
        assert not any(isinstance(callback, CheckpointCallback) for callback in self.callbacks)
        humans = [callback for callback in self.callbacks if isinstance(callback, HumanCoTraining)]
        self.checkpoint = RunCheckpoint(os.path.join(self.save_path, "checkpoints"), max(save_freq, 0),
                                        env_name=str(self.env_name), humans=humans)
        self.callbacks.append(self.checkpoint)

    def learn(self, model: BaseAlgorithm) -> None:
        kwargs: dict[str, Any] = {"reset_num_timesteps": not self.continue_training}
        if self.log_interval > -1:
            kwargs["log_interval"] = self.log_interval
        elif self.log_interval < -1:
            kwargs["log_interval"] = None
        if self.callbacks:
            kwargs["callback"] = self.callbacks
        try:
            model.learn(self.n_timesteps, **kwargs)
        finally:
            assert model.env is not None
            model.env.close()
        if self.checkpoint is not None and self.checkpoint.signum is not None:
            if self.checkpoint.saved is None:  # the signal came at the budget's last step: the run is finished
                self.save_trained_model(model)
            raise TrainingInterrupted(self.checkpoint.signum, model.num_timesteps, self.checkpoint.saved)

    def save_trained_model(self, model: BaseAlgorithm) -> None:
        print(f"Saving to {self.save_path}")
        save_atomically(model.save, f"{self.save_path}/{self.env_name}.zip")
        if hasattr(model, "save_replay_buffer") and self.save_replay_buffer:
            save_atomically(model.save_replay_buffer, os.path.join(self.save_path, "replay_buffer.pkl"))
        normalize = model.get_vec_normalize_env()
        if self.normalize and normalize is not None:
            save_atomically(lambda path: normalize.save(str(path)), os.path.join(self.params_path, "vecnormalize.pkl"))


def register_algorithms() -> None:
    """Make our algorithm keys known to rl_zoo3 (idempotent)."""
    rl_zoo3.ALGOS.update(ZOO_ALGORITHMS)


def prepare_arguments(command: str, arguments: list[str]) -> list[str]:
    """The rl_zoo3 arguments with our defaults added; checks the hyperparameter file for ``train``."""
    if command not in COMMANDS:
        raise SystemExit(f"unknown command {command!r}; use one of {list(COMMANDS)}\n{USAGE}")
    arguments = list(arguments)
    if "--gym-packages" not in arguments:
        arguments += ["--gym-packages", "humanaware_envs"]
    if not {"-f", "--log-folder"} & set(arguments):
        arguments += ["-f", LOG_FOLDER]
    if command == "enjoy" and "--no-render" not in arguments and not os.environ.get("DISPLAY"):
        arguments.append("--no-render")  # no screen to render to: rl_zoo3 would wait on a window that never opens
    if command == "train" and not {"-h", "--help"} & set(arguments):
        known, _ = _train_parser().parse_known_args(arguments)
        if known.algo is None or known.env is None:
            raise SystemExit("train needs --algo and --env (see: python -m sb3_humanaware.experiments.zoo train --help)")
        if known.conf_file is not None and known.conf_file not in PRESETS \
                and not str(known.conf_file).endswith((".yml", ".yaml")):
            raise SystemExit(f"--conf-file {known.conf_file!r}: only YAML files (.yml, .yaml) or a packaged preset "
                             f"({', '.join(PRESETS)}) are read here; rl_zoo3's Python-module configs would run their code")
        if known.algo not in ZOO_ALGORITHMS:
            return arguments  # one of rl_zoo3's own algorithms: its own file and checks
        check_env_id(known.env)
        if known.conf_file is None:
            arguments += ["--conf-file", str(default_config(known.algo))]
        elif known.conf_file in PRESETS:  # a packaged preset by name: the zoo needs its path
            path = str(config_path(known.algo, known.conf_file))
            flag = max(i for i, word in enumerate(arguments) if word in ("-conf", "--conf-file")  # argparse: the last wins
                       or word.startswith(("-conf=", "--conf-file=")))
            arguments[flag:flag + (1 if "=" in arguments[flag] else 2)] = ["--conf-file", path]
        entry = load_entry(known.algo, known.env, known.conf_file)
        if known.num_threads is None:
            arguments += ["--num-threads", "1"]
        n_envs = parse_pairs(known.hyperparams, "-params").get("n_envs", entry.get("n_envs", 1))
        if known.vec_env is None and isinstance(n_envs, int) and n_envs > 1:
            arguments += ["--vec-env", "subproc"]
    return arguments


MONITOR_ORDER_WARNING = "HumanInTheLoop wraps a Monitor"


def _ignore_in_workers(message: str) -> None:
    """Ignore warnings starting with ``message`` here and in the SubprocVecEnv workers: those are fresh
    interpreters (forkserver) that read ``PYTHONWARNINGS`` rather than inherit this process's filters."""
    warnings.filterwarnings("ignore", message=re.escape(message))
    option, present = f"ignore:{message}", os.environ.get("PYTHONWARNINGS", "")
    if option not in present.split(","):
        os.environ["PYTHONWARNINGS"] = ",".join(filter(None, (present, option)))


def _train_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument("--algo")
    parser.add_argument("--env")
    parser.add_argument("-conf", "--conf-file", dest="conf_file")
    parser.add_argument("--num-threads", dest="num_threads")
    parser.add_argument("--vec-env", dest="vec_env")
    parser.add_argument("-params", "--hyperparams", dest="hyperparams", nargs="+", default=[])
    return parser


def run(argv: list[str]) -> None:
    """Run rl_zoo3's ``train`` or ``enjoy`` with our algorithms registered; errors are raised
    (:class:`ConfigError`, :class:`TrainingInterrupted`)."""
    if not argv:
        raise SystemExit(USAGE)
    if argv[0] in ("-h", "--help"):
        print(HELP)
        return
    command, arguments = argv[0], prepare_arguments(argv[0], argv[1:])
    register_algorithms()
    rl_zoo3.train.ExperimentManager = ResumingExperimentManager
    rl_zoo3.train.StoreDict = LiteralDict
    _ignore_in_workers(MONITOR_ORDER_WARNING)  # the zoo's order, see above
    sys.argv = [f"sb3_humanaware.experiments.zoo {command}", *arguments]
    with _workers_outlive_sigterm():
        if command == "train":
            rl_zoo3.train.train()
        else:
            enjoy = importlib.import_module("rl_zoo3.enjoy")  # imported late: it needs requests (the zoo extra)
            enjoy.StoreDict = LiteralDict
            enjoy.enjoy()


@contextmanager
def _workers_outlive_sigterm() -> Iterator[None]:
    """For the workers started inside the block (which the zoo closes, however it ends), set
    :data:`~sb3_humanaware.common.human_in_the_loop.WORKERS_OUTLIVE_SIGTERM`; restore it after."""
    previous = os.environ.get(WORKERS_OUTLIVE_SIGTERM)
    os.environ[WORKERS_OUTLIVE_SIGTERM] = "1"
    try:
        yield
    finally:
        if previous is None:
            os.environ.pop(WORKERS_OUTLIVE_SIGTERM, None)
        else:
            os.environ[WORKERS_OUTLIVE_SIGTERM] = previous


def main(argv: list[str] | None = None) -> None:
    """The command line: :func:`run`, with errors as one line and interrupts as exit status 128 + signal."""
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        run(argv)
    except ConfigError as error:
        raise SystemExit(f"sb3_humanaware.experiments.zoo: {error}") from None
    except TrainingInterrupted as interrupted:
        print(f"sb3_humanaware.experiments.zoo: {interrupted}", file=sys.stderr)
        raise SystemExit(128 + interrupted.signum) from None
    except KeyboardInterrupt:
        print("sb3_humanaware.experiments.zoo: stopped at once by a second Ctrl-C; the last complete checkpoint stays", file=sys.stderr)
        raise SystemExit(130) from None


if __name__ == "__main__":
    main()
