"""Preference features and the named preference settings.

A person in these tasks cares about *how* the robot works, through five per-step
features, each <= 0 (Assistive Gym's ``human_preferences``):

1. ``velocity``          -||end-effector linear velocity||
2. ``force_nontarget``   -(contact force on the person outside the target)
3. ``high_forces``       -(tool force on the person) when it is >= 10 N, else 0
4. ``particle_hit``      -(number of still-active particles that touched the person)
5. ``particle_velocity`` -(sum of speeds of the particles entering the mouth)

The person's reward is ``task_reward + weights @ features``.  The weights are the
person's private state: they reach only the human's reward and the evaluation.
"""
from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

PREFERENCE_FEATURES: tuple[str, ...] = (
    "velocity",
    "force_nontarget",
    "high_forces",
    "particle_hit",
    "particle_velocity",
)

HIGH_FORCE_THRESHOLD = 10.0  # newtons

# The paper's appendix table of preference settings; the last two columns come from the authors' settings file.
PREFERENCE_SETTINGS: Mapping[str, tuple[float, ...]] = {
    "setting0": (0.25, 0.01, 0.05, 1.0, 1.0),
    "setting1": (0.25, 0.01, 0.5, 10.0, 10.0),
    "setting2": (0.25, 0.1, 5.0, 1.0, 1.0),
    "setting3": (0.025, 0.001, 0.005, 0.1, 0.1),
    "setting4": (0.025, 0.1, 0.005, 10.0, 0.1),
}
DEFAULT_SETTING = "setting0"


def resolve_preference_weights(
    preference: str | None = DEFAULT_SETTING,
    preference_weights: Sequence[float] | Mapping[str, float] | None = None,
) -> np.ndarray:
    """Return the weight vector for a named setting or for explicit weights.

    :param preference: one of ``PREFERENCE_SETTINGS`` (ignored if weights are given).
    :param preference_weights: five weights in ``PREFERENCE_FEATURES`` order, or a
        mapping from feature name to weight (missing names weigh 0).
    """
    if preference_weights is not None:
        if isinstance(preference_weights, Mapping):
            unknown = set(preference_weights) - set(PREFERENCE_FEATURES)
            if unknown:
                raise ValueError(
                    f"unknown preference feature(s) {sorted(unknown)}; valid features: {list(PREFERENCE_FEATURES)}"
                )
            weights = np.array([float(preference_weights.get(n, 0.0)) for n in PREFERENCE_FEATURES])
        else:
            weights = np.asarray(preference_weights, dtype=np.float64).reshape(-1)
            if weights.shape != (len(PREFERENCE_FEATURES),):
                raise ValueError(
                    f"preference_weights must have {len(PREFERENCE_FEATURES)} entries "
                    f"({', '.join(PREFERENCE_FEATURES)}), got shape {weights.shape}"
                )
        if not np.all(np.isfinite(weights)):
            raise ValueError(f"preference_weights must be finite, got {weights.tolist()}")
        return weights
    if preference not in PREFERENCE_SETTINGS:
        raise ValueError(
            f"unknown preference setting {preference!r}; valid settings: {list(PREFERENCE_SETTINGS)} "
            "(or pass preference_weights=)"
        )
    return np.array(PREFERENCE_SETTINGS[preference], dtype=np.float64)


def preference_features(ee_speed: float, total_force: float, tool_force: float, tool_is_nontarget: bool,
                        hits: int = 0, mouth_speed: float = 0.0) -> np.ndarray:
    """The five raw features of one step, ``PREFERENCE_FEATURES`` order (Assistive Gym's ``human_preferences``).

    :param ee_speed: end-effector speed.
    :param total_force: normal force of the robot body and the whole tool on the person.
    :param tool_force: the tool's force at the target (the spoon or cup; Bed Bathing: the cloth link).
    :param tool_is_nontarget: Feeding and Drinking count the tool in ``force_nontarget`` (the reference's
        ``-total``); other tasks count only what is not the tool's target force (``-(total - tool)``).
    :param hits: particles that touched the person this step.
    :param mouth_speed: summed speed of the particles that entered the mouth this step.
    """
    nontarget = total_force if tool_is_nontarget else total_force - tool_force
    high = -tool_force if tool_force >= HIGH_FORCE_THRESHOLD else 0.0
    return np.array([-ee_speed, -nontarget, high, -float(hits), -mouth_speed])
