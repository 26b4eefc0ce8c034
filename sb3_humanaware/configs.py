"""rl-zoo style hyperparameter files: the packaged defaults, safe loading and validation.

A file maps env ids (or ``default``) to an entry of zoo keys (:data:`ZOO_KEYS`) and keyword arguments
of the algorithm's constructor. :func:`load_entry` reads a file with ``yaml.safe_load`` and checks the
entry for an env id: unknown keys and bad values fail with a message naming the key and what is allowed.
The packaged files (``sb3_humanaware/zoo_configs/<algo>.yml``, also ``zoo_configs/`` in the repository)
are used when no file is given, so the CLI works without a checkout.
"""
from __future__ import annotations

import inspect
from pathlib import Path
from typing import Any

import yaml
from humanaware_envs.preferences import PREFERENCE_SETTINGS
from humanaware_envs.registration import ENV_IDS
from stable_baselines3 import PPO, TD3
from stable_baselines3.common.base_class import BaseAlgorithm

from sb3_humanaware.maddpg import MADDPG
from sb3_humanaware.ppo import HumanAwarePPO

CONFIG_DIR = Path(__file__).with_name("zoo_configs")
#: Algorithm keys trained through rl_zoo3 (its ``--algo`` names) and their classes; ``ppo_coopt`` is PPO on the
#: co-opt reward (its own key, so its runs and default file are its own).
ZOO_ALGORITHMS: dict[str, type[BaseAlgorithm]] = {
    "humanaware_ppo": HumanAwarePPO,
    "ppo": PPO,
    "ppo_coopt": PPO,
    "td3": TD3,
}
#: Every algorithm key of the CLI: the zoo's and MADDPG (two learners on the PettingZoo view; trained by us).
ALGORITHMS: dict[str, type] = {**ZOO_ALGORITHMS, "maddpg": MADDPG}
#: Keys rl_zoo3's ExperimentManager consumes itself (everything else goes to the constructor).
ZOO_KEYS = frozenset({
    "n_timesteps", "policy", "n_envs", "normalize", "env_wrapper", "vec_env_wrapper",
    "callback", "frame_stack", "env_kwargs", "monitor_kwargs", "noise_type", "noise_std", "policy_kwargs",
})
_NOT_FROM_YAML = {"self", "policy", "env", "device", "verbose", "seed", "tensorboard_log", "_init_setup_model",
                  "observation_spaces", "action_spaces", "vec_env_cls"}


class ConfigError(ValueError):
    """A hyperparameter file or entry that cannot be used."""


def default_config(algo: str) -> Path:
    """The packaged hyperparameter file of an algorithm key."""
    _check_algo(algo)
    return CONFIG_DIR / f"{algo}.yml"


def _check_algo(algo: str) -> None:
    if algo not in ALGORITHMS:
        raise ConfigError(f"unknown algorithm {algo!r}; valid: {sorted(ALGORITHMS)}")


def constructor_keys(algo: str) -> set[str]:
    """The constructor arguments a YAML entry may set for ``algo``."""
    _check_algo(algo)
    return set(inspect.signature(ALGORITHMS[algo].__init__).parameters) - _NOT_FROM_YAML - {"policy_kwargs"}


def load_file(path: str | Path) -> dict[str, Any]:
    """Read a hyperparameter file with the safe YAML loader; it must map env ids (or ``default``) to entries."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"hyperparameter file not found: {path}")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as error:
        raise ConfigError(f"{path} is not valid YAML: {error}") from error
    if not isinstance(data, dict) or not all(isinstance(v, dict) for v in data.values()):
        raise ConfigError(f"{path} must map env ids (or 'default') to mappings of hyperparameters")
    return data


def load_entry(algo: str, env_id: str, path: str | Path | None = None) -> dict[str, Any]:
    """The validated entry for ``env_id`` (falling back to ``default``) of ``path`` or the packaged file."""
    path = Path(path) if path is not None else default_config(algo)
    data = load_file(path)
    entry = data.get(env_id, data.get("default"))
    if entry is None:
        raise ConfigError(f"{path} has no entry for {env_id!r} and no 'default'; it has {sorted(data)}")
    validate_entry(algo, dict(entry), where=f"{path} [{env_id}]")
    return dict(entry)


def validate_entry(algo: str, entry: dict[str, Any], where: str = "entry") -> None:
    """Check an entry's keys and the values this package cares about; raise :class:`ConfigError` naming them."""
    allowed = ZOO_KEYS | constructor_keys(algo)
    unknown = sorted(set(entry) - allowed)
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {unknown} for {algo}; allowed: {sorted(allowed)}")
    if "n_timesteps" not in entry:
        raise ConfigError(f"{where}: n_timesteps is required")
    _check(where, "n_timesteps", entry["n_timesteps"], lambda v: isinstance(v, (int, float)) and v > 0, "a number > 0")
    _check(where, "n_envs", entry.get("n_envs", 1), lambda v: isinstance(v, int) and v >= 1, "an integer >= 1")
    _check(where, "policy", entry.get("policy", "MlpPolicy"), lambda v: isinstance(v, str), "a policy name")
    env_kwargs = entry.get("env_kwargs", {})
    _check(where, "env_kwargs", env_kwargs, lambda v: isinstance(v, dict), "a mapping")
    preference = env_kwargs.get("preference", "setting0")
    _check(where, "env_kwargs.preference", preference, lambda v: v in PREFERENCE_SETTINGS, f"one of {sorted(PREFERENCE_SETTINGS)}")
    for key in ("learning_rate", "gamma", "gae_lambda", "clip_range", "merge_ratio", "ent_coef", "tau"):
        if key in entry:
            _check(where, key, entry[key], lambda v: isinstance(v, (int, float)) and v >= 0, "a number >= 0")
    for key in ("gamma", "gae_lambda", "merge_ratio"):
        if key in entry:
            _check(where, key, entry[key], lambda v: v <= 1, "a number in [0, 1]")
    for key in ("env_wrapper", "vec_env_wrapper", "callback"):
        if key in entry:
            _check(where, key, entry[key], _is_dotted_list, "a dotted path or a list of paths / {path: {kwargs}}")


def _is_dotted_list(value: Any) -> bool:
    items = value if isinstance(value, list) else [value]
    for item in items:
        if isinstance(item, dict):
            if len(item) != 1 or not isinstance(next(iter(item.values())) or {}, dict):
                return False
            item = next(iter(item))
        if not isinstance(item, str) or "." not in item:
            return False
    return True


def _check(where: str, key: str, value: Any, ok: Any, allowed: str) -> None:
    if not ok(value):
        raise ConfigError(f"{where}: bad value {value!r} for {key}; allowed: {allowed}")


def check_env_id(env_id: str) -> None:
    """Raise :class:`ConfigError` for an env id this package does not register."""
    if env_id not in ENV_IDS:
        raise ConfigError(f"unknown env id {env_id!r}; valid ids: {list(ENV_IDS)}")
