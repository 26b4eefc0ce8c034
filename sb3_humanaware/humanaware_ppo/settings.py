"""HumanAwarePPO's grouped options, ``anticipation_kwargs`` and ``utility_kwargs``, validated once, here.

Each group is a frozen dataclass built from a plain mapping (what a YAML file or ``--params`` gives):
unknown keys and bad values raise a ``ValueError`` that names the key and what is allowed. The model keeps
the mapping (plain JSON in its zip) and rebuilds the dataclass when it is loaded.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, TypeVar

#: Predictor architectures (:class:`~sb3_humanaware.humanaware_ppo.anticipation.MotionPredictor`).
ARCHITECTURES = ("mlp", "transformer")
#: Frames the predictor outputs, and so the largest fixed foresight.
HORIZON = 10
#: The likelihood's alternative episodes for demonstrations (:mod:`~sb3_humanaware.humanaware_ppo.utility.update`).
ALTERNATIVES = ("replay", "counterfactual", "archive")
#: The evidence of the posterior: passive demonstrations, the person's answers, or both.
FEEDBACK = ("replay", "queries", "both")
#: How query pairs are chosen.
QUERY_SELECTIONS = ("information", "random")
#: Ways of combining the rounds of evidence (:mod:`~sb3_humanaware.humanaware_ppo.utility.posterior`).
MERGES = ("power", "mixture")
#: Supports of the prior on the utility direction: every feature a cost (weights >= 0), or either sign.
PRIORS = ("nonnegative", "half")

Settings = TypeVar("Settings", bound="_Group")


class _Group:
    """A group of options built from a mapping, with one error per bad key."""

    group: str = "options"

    @classmethod
    def from_kwargs(cls: type[Settings], kwargs: Mapping[str, Any] | None) -> Settings:
        """The settings of ``kwargs`` (None: all defaults); unknown keys are refused with the allowed ones."""
        kwargs = dict(kwargs or {})
        allowed = [f.name for f in dataclasses.fields(cls)]  # type: ignore[arg-type]
        unknown = sorted(set(kwargs) - set(allowed))
        if unknown:
            raise ValueError(f"{cls.group}: unknown key(s) {unknown}; allowed: {allowed}")
        return cls(**kwargs)

    def to_kwargs(self) -> dict[str, Any]:
        """The settings as a plain mapping (what the model saves)."""
        return dataclasses.asdict(self)  # type: ignore[call-overload]

    def _count(self, name: str, minimum: int = 1) -> None:
        value = getattr(self, name)
        if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
            raise ValueError(f"{self.group}: {name} must be an integer >= {minimum}, got {value!r}")

    def _choice(self, name: str, choices: tuple[str, ...]) -> None:
        value = getattr(self, name)
        if value not in choices:
            raise ValueError(f"{self.group}: unknown {name} {value!r}; valid: {list(choices)}")

    def _number(self, name: str, low: float, high: float = math.inf, strict: bool = False,
                allow_none: bool = False) -> None:
        value = getattr(self, name)
        if allow_none and value is None:
            return
        number = not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(value)
        if not number or value > high or (value <= low if strict else value < low):
            bound = f"> {low}" if strict else f">= {low}"
            upper = f" and <= {high}" if math.isfinite(high) else ""
            none = " or None" if allow_none else ""
            raise ValueError(f"{self.group}: {name} must be a number {bound}{upper}{none}, got {value!r}")


def check_foresight(foresight: Any, horizon: int = HORIZON) -> str | int:
    """Validate a foresight setting: ``"dynamic"``, 0 (the current true joints, no prediction) or 1 … horizon."""
    if foresight == "dynamic":
        return foresight
    if isinstance(foresight, int) and not isinstance(foresight, bool) and 0 <= foresight <= horizon:
        return int(foresight)
    raise ValueError(f"foresight must be 'dynamic' or an integer in 0..{horizon} (0: true current joints), got {foresight!r}")


def check_rationality(rationality: Any, name: str = "rationality") -> None:
    """``"inferred"`` or a finite number > 0; anything else is refused with a message naming what is allowed."""
    if rationality == "inferred":
        return
    if isinstance(rationality, bool) or not isinstance(rationality, (int, float)) or not math.isfinite(rationality) \
            or rationality <= 0:
        raise ValueError(f"{name} must be 'inferred' or a number > 0, got {rationality!r}")


@dataclass(frozen=True)
class AnticipationSettings(_Group):
    """``anticipation_kwargs``: what the robot is shown of the person's future, and how the predictor learns.

    :param foresight: ``"dynamic"`` (the paper's 10/8/5 frames ahead), a fixed number of frames 1 … 10, or 0
        (append the current true human joints, no prediction: an ablation).
    :param architecture: ``"mlp"`` or ``"transformer"``.
    :param predictor_kwargs: sizes of the predictor (the paper's transformer:
        ``dict(d_model=256, n_heads=8, d_ff=1024, n_layers=3)``).
    :param interval: rollouts between predictor fits (the first after rollout 1).
    :param epochs: passes over the windows per fit.
    :param learning_rate: the predictor's Adam learning rate.
    :param batch_size: windows per minibatch.
    :param windows: at most this many (the latest) windows per fit.
    """

    group = "anticipation_kwargs"

    foresight: str | int = "dynamic"
    architecture: str = "mlp"
    predictor_kwargs: dict[str, Any] = field(default_factory=dict)
    interval: int = 5
    epochs: int = 20
    learning_rate: float = 1e-3
    batch_size: int = 256
    windows: int = 10_000

    def __post_init__(self) -> None:
        try:
            check_foresight(self.foresight)
        except ValueError as error:
            raise ValueError(f"{self.group}: {error}") from None
        self._choice("architecture", ARCHITECTURES)
        if not isinstance(self.predictor_kwargs, Mapping):
            raise ValueError(f"{self.group}: predictor_kwargs must be a mapping, got {self.predictor_kwargs!r}")
        for name in ("interval", "epochs", "batch_size", "windows"):
            self._count(name)
        self._number("learning_rate", 0.0, strict=True)


@dataclass(frozen=True)
class UtilitySettings(_Group):
    """``utility_kwargs``: the evidence, the posterior and the robot's estimated preference term.

    :param interval: rollouts between posterior updates.
    :param feedback: ``"both"`` (demonstrations and the person's answers, one posterior), ``"replay"``
        (demonstrations only: the paper's interaction-only inference) or ``"queries"`` (answers only).
    :param alternatives: a demonstration's alternatives: ``"replay"`` (its own replay with the same robot actions
        and a person who holds still), ``"counterfactual"`` (new episodes of the robot with a still person,
        unpaired) or ``"archive"`` (earlier training episodes).
    :param counterfactual_episodes: replayed (or counterfactual) episodes per update.
    :param archive_size: earlier episodes kept as alternatives in archive mode.
    :param queries_per_update: queries asked per update (feedback ``"queries"`` / ``"both"``).
    :param query_budget: queries asked in the whole run, at most.
    :param query_candidates: the latest this many training episodes are the queries' candidates.
    :param query_selection: ``"information"`` (the pair with the most mutual information) or ``"random"``.
    :param query_rationality: the simulated person's β per task-reward unit when answering (its side; the
        posterior infers its own).
    :param merge: ``"power"`` (one posterior over all evidence, rounds weighted γ^age) or ``"mixture"``
        (per-round posteriors mixed, p_k = γ p_{k−1} + (1−γ) q_k).
    :param merge_ratio: γ, the weight on the previous belief (1 with ``"power"``: no forgetting).
    :param evidence_size: at most this many choices are stored (and saved), the oldest dropped first.
    :param prior: ``"nonnegative"`` (the person's weights are >= 0: the features are costs) or ``"half"``.
    :param rationality: ``"inferred"`` (β sampled with the weights) or a fixed β.
    :param preference_scale: c in the robot's term gate · c · confidence · ŵ·φ_t (ŵ in task-reward units).
    :param preference_max_spread: the term's per-episode spread is at most this times the task return's
        (None: no bound).
    :param success_gate_episodes: the gate is the success rate of this many latest training episodes.
    """

    group = "utility_kwargs"

    interval: int = 5
    feedback: str = "both"
    alternatives: str = "replay"
    counterfactual_episodes: int = 10
    archive_size: int = 300
    queries_per_update: int = 10
    query_budget: int = 200
    query_candidates: int = 30
    query_selection: str = "information"
    query_rationality: float = 1.0
    merge: str = "power"
    merge_ratio: float = 1.0
    evidence_size: int = 2000
    prior: str = "nonnegative"
    rationality: float | str = "inferred"
    preference_scale: float = 1.0
    preference_max_spread: float | None = 1.0
    success_gate_episodes: int = 20

    def __post_init__(self) -> None:
        for name, choices in (("feedback", FEEDBACK), ("alternatives", ALTERNATIVES),
                              ("query_selection", QUERY_SELECTIONS), ("merge", MERGES), ("prior", PRIORS)):
            self._choice(name, choices)
        for name in ("interval", "counterfactual_episodes", "archive_size", "evidence_size", "success_gate_episodes"):
            self._count(name)
        self._count("query_candidates", 2)
        asks = self.feedback != "replay"
        for name in ("queries_per_update", "query_budget"):
            self._count(name, 1 if asks else 0)
        self._number("query_rationality", 0.0, strict=True)
        self._number("merge_ratio", 0.0, 1.0)
        self._number("preference_scale", 0.0)
        self._number("preference_max_spread", 0.0, strict=True, allow_none=True)
        try:
            check_rationality(self.rationality)
        except ValueError as error:
            raise ValueError(f"{self.group}: {error}") from None

    @property
    def demonstrations(self) -> bool:
        """Whether the posterior learns from the training episodes (passive demonstrations)."""
        return self.feedback in ("replay", "both")

    @property
    def queries(self) -> bool:
        """Whether the simulated person is asked questions (explicit feedback)."""
        return self.feedback in ("queries", "both")
