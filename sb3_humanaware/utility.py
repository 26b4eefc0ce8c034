"""The utility module: one posterior over the person's preference weights, its feedback and its callback.

**Data.** One record per episode, Ψ(ξ) = [R(ξ), Φ(ξ)]: the episode's task return R (the task reward is
shared by robot and person and known to the robot) and Φ = Σ_t φ_t, the raw per-step preference features
of ``info["preference_features"]`` (all ≤ 0). Each dimension is divided by a scale s_i, the standard
deviation over the first evidence in which it varies, then frozen: the likelihood means the same all run
long and no feature dominates by its units (Newtons against particle counts).

**Evidence** is a list of *choices*: a chosen record against alternatives, of two kinds:

- ``"demonstration"`` (passive, the paper's interaction-only inference): a training episode against its
  alternatives (by default its own replay with a person who holds still, :class:`UtilityInference`);
- ``"answer"`` (explicit feedback): the person was shown two episodes and said which it preferred.

**Likelihood** (contrastive DemPref / MaxEnt, method.md §6.4 b; for an answer it is Bradley–Terry). The
person's utility is its own reward, R + w·Φ, so in scaled units it is Boltzmann-rational along a unit
direction v = [v_R, v_Φ] ∝ [s_R, w ⊙ s_Φ] with v_R > 0, with a rationality β_k per kind of evidence::

    log p(choice | v, β) = θ·Ψ̃(chosen) − log Σ_{ξ' ∈ {chosen} ∪ A} exp(θ·Ψ̃(ξ')),   θ = β_k·v,  Ψ̃ = Ψ / s

**Rationality is inferred** (``rationality="inferred"``, default): the sampler draws the unnormalised
θ = β·v as (v, log β_k) with a log-normal prior on each β_k (:data:`RATIONALITY_PRIOR`), so sharp choosers
give sharp posteriors and noisy ones flat posteriors. A number fixes β for both kinds (the old behaviour).

**Prior on v.** Uniform on the part of the sphere allowed by ``prior``: ``"nonnegative"`` (default) v ≥ 0 —
every feature is a cost (φ ≤ 0) the person may weigh from 0 up, never enjoy, and the task is valued;
``"half"``: only v_R > 0.

**Merging** with the merge ratio γ (``merge_ratio``), the weight on the previous belief, two ways:

- ``merge="power"`` (default): one posterior over *all* stored evidence, each round's log-likelihood
  weighted by γ^(age in rounds)::

      log p_k(v, β) = log p_0(v, β) + Σ_{j ≤ k} γ^(k−j) ℓ_j(v, β),

  i.e. p_k ∝ p_{k−1}^γ · L_k. γ = 1 (default) is exact Bayesian accumulation (no forgetting); γ < 1 forgets
  exponentially; γ = 0 keeps only the latest round.
- ``merge="mixture"`` (the 0.3.0 behaviour): each round's posterior q_k from that round's evidence alone
  (a flat prior), mixed with the previous sample set: p_k = γ·p_{k−1} + (1−γ)·q_k (round(γ·N) old samples).

The authors' ``--merge-alpha`` α averaged sample rows, new·α + old·(1−α), i.e. an exponential moving
average of posterior means with weight α on the new one: it corresponds to γ = 1 − α of ``"mixture"``.

**Evidence is bounded**: at most ``evidence_size`` choices are kept (the oldest go first) and rounds whose
weight γ^age has fallen below 1e-6 are dropped. It is saved with the model as tensors.

**Reward.** :meth:`PreferencePosterior.shaping` returns the robot's weights on raw per-step features,
``scale · confidence · (v̂_Φ / s_Φ) · (s_R / v̂_R)`` in task-reward units, where v̂ is the normalised mean
of the samples and ``confidence`` ∈ [0, 1] grows from 0 (the samples spread as the prior's) to 1 (all
samples agree): (‖v̄‖ − r_0) / (1 − r_0), r_0 the prior's ‖v̄‖. The weights are then shrunk, if needed, so
that their term's per-episode standard deviation over the stored episodes is at most ``max_spread`` times
the task return's. The true weights never enter this module's posterior: :class:`UtilityInference` reads
them only to log ``utility/cos_true``, and the person's side (:mod:`sb3_humanaware.oracle`) reads them from
the env to answer queries, returning one bit per answer.
"""
from __future__ import annotations

import dataclasses
import time
from collections import deque
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, NamedTuple, Sequence

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback

from sb3_humanaware.callbacks import rollout_index
from sb3_humanaware.normalization import normalized
from sb3_humanaware.oracle import PreferenceOracle
from sb3_humanaware.wrappers import HumanInTheLoop

#: Kinds of evidence; each has its own rationality β.
EVIDENCE_KINDS = ("demonstration", "answer")
#: Ways of combining the rounds of evidence (see the module docstring).
MERGES = ("power", "mixture")
#: Log-normal prior on each β (in scaled units): (median, standard deviation of log β).
RATIONALITY_PRIOR = (3.0, 1.5)
_PRIOR_DRAWS = 200_000
_NEGLIGIBLE_WEIGHT = 1e-6


def _normalise(vectors: np.ndarray) -> np.ndarray:
    return vectors / np.linalg.norm(vectors, axis=-1, keepdims=True)


def choice_log_likelihoods(thetas: np.ndarray, chosen: np.ndarray, alternatives: np.ndarray) -> np.ndarray:
    """Log-probability of each choice under each θ (softmax over the chosen record and its alternatives).

    :param thetas: ``(C, n)`` unnormalised utility weights θ = β·v in scaled units (one per chain).
    :param chosen: ``(D, n)`` scaled records of what was chosen.
    :param alternatives: scaled records of the alternatives: ``(A, n)``, one set shared by every choice, or
        ``(D, K, n)``, K of each choice's own (paired: a replay, the other episode of a query).
    :return: ``(D, C)``.
    """
    thetas = thetas.astype(chosen.dtype, copy=False)
    picked = chosen @ thetas.T  # (D, C)
    alt = alternatives @ thetas.T  # (A, C) or (D, K, C)
    alt_max = alt.max(axis=-2, keepdims=True)
    log_sum_alt = (alt_max + np.log(np.exp(alt - alt_max).sum(axis=-2, keepdims=True)))[..., 0, :]  # (C,) or (D, C)
    return picked - np.logaddexp(log_sum_alt, picked)


def log_likelihood(thetas: np.ndarray, chosen: np.ndarray, alternatives: np.ndarray,
                   weights: np.ndarray | None = None) -> np.ndarray:
    """Σ over choices (each weighted by ``weights``, default 1) of :func:`choice_log_likelihoods`: ``(C,)``."""
    rows = choice_log_likelihoods(thetas, chosen, alternatives)
    return rows.sum(axis=0) if weights is None else weights.astype(rows.dtype) @ rows


@dataclass(frozen=True)
class SamplerSettings:
    """Metropolis–Hastings on the sphere × log β: ``n_chains`` chains, ``burn_in`` steps, then ``n_samples`` kept
    in all, every ``thin``-th step; ``proposal_std`` is the initial Gaussian step of v (tuned during burn-in;
    log β steps twice as far)."""

    n_samples: int = 2000
    n_chains: int = 40
    burn_in: int = 300
    thin: int = 10
    proposal_std: float = 0.1


#: A cheaper sampler for refreshing the posterior between two queries (warm-started from the last samples).
REFRESH_SAMPLER = SamplerSettings(n_samples=400, n_chains=40, burn_in=60, thin=5)

_PRIORS = {
    "nonnegative": lambda v: np.all(v >= 0, axis=1) & (v[:, 0] > 0),
    "half": lambda v: v[:, 0] > 0,
}
PRIORS = tuple(_PRIORS)


def sample_prior(prior: str, size: int, dim: int, rng: np.random.Generator) -> np.ndarray:
    """``size`` unit vectors uniform on the part of the sphere that ``prior`` allows."""
    draws = _normalise(rng.standard_normal((size, dim)))
    if prior == "nonnegative":
        return np.abs(draws)
    draws[:, 0] = np.abs(draws[:, 0])
    return draws


@lru_cache(maxsize=16)
def prior_mean(prior: str, dim: int) -> tuple[float, ...]:
    """The prior's mean of v (not normalised; a fixed Monte-Carlo estimate): its length r_0 is the prior's spread."""
    return tuple(sample_prior(prior, _PRIOR_DRAWS, dim, np.random.default_rng(0)).mean(axis=0))


class _Block(NamedTuple):
    """Scaled choices that share a kind and an alternatives shape, with a weight per choice."""

    kind: int
    chosen: np.ndarray
    alternatives: np.ndarray
    weights: np.ndarray


def sample_posterior(
    blocks: Sequence[_Block],
    dim: int,
    rng: np.random.Generator,
    settings: SamplerSettings = SamplerSettings(),
    prior: str = "nonnegative",
    fixed_rationality: float | None = None,
    start: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, float]:
    """Samples of (v, log β_k) from the prior times the weighted choice likelihoods.

    :param blocks: the evidence (no blocks: the prior).
    :param dim: n + 1.
    :param fixed_rationality: β for every kind (not sampled); None: sampled with :data:`RATIONALITY_PRIOR`.
    :param start: samples (v, log β) to start the chains from (warm start); default prior draws.
    :return: ``(n_samples, dim)`` unit samples of v, ``(n_samples, kinds)`` of log β, the acceptance rate.
    """
    n_chains, n_kinds = settings.n_chains, len(EVIDENCE_KINDS)
    median, log_std = RATIONALITY_PRIOR
    if start is not None and len(start[0]):
        pick = rng.integers(len(start[0]), size=n_chains)
        chains, log_beta = start[0][pick].copy(), start[1][pick].copy()
    else:
        chains = sample_prior(prior, n_chains, dim, rng)
        log_beta = np.log(median) + log_std * rng.standard_normal((n_chains, n_kinds))
    if fixed_rationality is not None:
        log_beta[:] = np.log(fixed_rationality)
    allowed = _PRIORS[prior]

    def density(v: np.ndarray, lb: np.ndarray) -> np.ndarray:
        total = np.zeros(len(v))
        if fixed_rationality is None:
            total -= 0.5 * (((lb - np.log(median)) / log_std) ** 2).sum(axis=1)
        for block in blocks:
            total += log_likelihood(np.exp(lb[:, block.kind])[:, None] * v, block.chosen, block.alternatives, block.weights)
        return total

    current = density(chains, log_beta)
    step = np.full((n_chains, 1), settings.proposal_std)
    per_chain = -(-settings.n_samples // n_chains)
    kept_v, kept_b, accepted, proposed = [], [], 0, 0
    for i in range(settings.burn_in + per_chain * settings.thin):
        proposal = _normalise(chains + step * rng.standard_normal(chains.shape))
        proposal_beta = log_beta if fixed_rationality is not None else log_beta + 2 * step * rng.standard_normal(log_beta.shape)
        ok = allowed(proposal)
        proposal_density = np.full(n_chains, -np.inf)
        if ok.any():
            proposal_density[ok] = density(proposal[ok], proposal_beta[ok])
        accept = np.log(rng.random(n_chains)) < proposal_density - current
        chains[accept], log_beta[accept], current[accept] = proposal[accept], proposal_beta[accept], proposal_density[accept]
        if i < settings.burn_in:
            step *= np.exp(np.where(accept, 0.7, -0.3)[:, None] * 0.05)  # drifts to ~30 % acceptance
            continue
        accepted, proposed = accepted + int(accept.sum()), proposed + n_chains
        if (i - settings.burn_in) % settings.thin == settings.thin - 1:
            kept_v.append(chains.copy())
            kept_b.append(log_beta.copy())
    return (np.concatenate(kept_v)[: settings.n_samples], np.concatenate(kept_b)[: settings.n_samples],
            accepted / max(proposed, 1))


def merge_samples(previous: np.ndarray | None, new: np.ndarray, merge_ratio: float, rng: np.random.Generator) -> np.ndarray:
    """Mixture merge: round(γ·N) rows of ``previous`` (without replacement) and the rest from ``new``."""
    if previous is None or len(previous) == 0 or merge_ratio == 0.0:
        return new
    n_old = int(round(merge_ratio * len(new)))
    old = previous[rng.choice(len(previous), size=min(n_old, len(previous)), replace=False)]
    fresh = new[rng.choice(len(new), size=len(new) - len(old), replace=False)]
    return np.concatenate([old, fresh])


@dataclass
class Evidence:
    """One batch of choices of one kind, from one round: raw records ``chosen`` ``(D, n + 1)`` and their
    ``alternatives``, ``(D, K, n + 1)`` (each choice's own) or ``(A, n + 1)`` (shared)."""

    kind: str
    chosen: np.ndarray
    alternatives: np.ndarray
    round: int

    def __len__(self) -> int:
        return len(self.chosen)

    def drop_oldest(self, count: int) -> None:
        self.chosen = self.chosen[count:]
        if self.alternatives.ndim == 3:
            self.alternatives = self.alternatives[count:]


@dataclass(frozen=True)
class InferenceReport:
    """One resample: the estimate v̂ (unit, scaled units), acceptance, spread = 1 − ‖mean of samples‖ (0: certain),
    confidence (0: as spread as the prior, 1: certain), median β per kind, sizes and time."""

    direction: np.ndarray
    acceptance: float
    spread: float
    confidence: float
    rationality: dict[str, float]
    n_demonstrations: int
    n_alternatives: int
    n_evidence: int
    seconds: float


@dataclass(frozen=True)
class Shaping:
    """The robot's estimated preference term: ``weights`` on raw per-step features (task-reward units), the
    posterior's ``confidence`` already in them, and the ratio of the term's per-episode spread to the task
    return's over the stored episodes, after the bound (``spread_ratio``) and before it (``raw_spread_ratio``)."""

    weights: np.ndarray
    confidence: float
    spread_ratio: float
    raw_spread_ratio: float


class PreferencePosterior:
    """The posterior over the person's utility direction v (and rationality β), from all stored evidence.

    Episode records are rows ``[task return, Φ_1, …, Φ_n]`` (raw).

    :param n_features: number of preference features n.
    :param rationality: ``"inferred"`` (β per kind of evidence sampled with a log-normal prior) or a number
        (β fixed for every kind, the 0.3.0 behaviour).
    :param merge: ``"power"`` (one posterior over all evidence, rounds weighted γ^age) or ``"mixture"``.
    :param merge_ratio: γ, the weight on the previous belief (0 … 1); default 1 with ``"power"``: no forgetting.
    :param archive_size: how many earlier episodes serve as alternatives in archive mode.
    :param evidence_size: at most this many choices are kept (the oldest go first).
    :param prior: ``"nonnegative"`` (weights ≥ 0) or ``"half"`` (any sign; the task weight > 0).
    :param sampler: MCMC settings.
    :param seed: seed of the sampler's and the merge's random numbers.
    """

    def __init__(
        self,
        n_features: int,
        rationality: float | str = "inferred",
        merge: str = "power",
        merge_ratio: float = 1.0,
        archive_size: int = 300,
        evidence_size: int = 2000,
        prior: str = "nonnegative",
        sampler: SamplerSettings = SamplerSettings(),
        seed: int | None = None,
    ) -> None:
        if prior not in _PRIORS:
            raise ValueError(f"unknown prior {prior!r}; valid: {list(_PRIORS)}")
        if merge not in MERGES:
            raise ValueError(f"unknown merge {merge!r}; valid: {list(MERGES)}")
        if not 0.0 <= merge_ratio <= 1.0:
            raise ValueError(f"merge_ratio must be in [0, 1] (the weight on the previous belief), got {merge_ratio}")
        check_rationality(rationality)
        for name, value in (("archive_size", archive_size), ("evidence_size", evidence_size)):
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        self.n_features = n_features
        self.rationality = rationality
        self.merge, self.merge_ratio = merge, merge_ratio
        self.archive_size, self.evidence_size = archive_size, evidence_size
        self.prior = prior
        self.sampler = sampler
        self.rng = np.random.default_rng(seed)
        self.scales = np.full(n_features + 1, np.nan)
        self.archive = np.zeros((0, n_features + 1))
        self.evidence: list[Evidence] = []
        self.samples = np.zeros((0, n_features + 1))
        self.log_rationality = np.zeros((0, len(EVIDENCE_KINDS)))
        self.n_updates = 0
        self._start_round()

    # ----------------------------------------------------------------- the estimate
    @property
    def has_estimate(self) -> bool:
        return len(self.samples) > 0

    def direction(self) -> np.ndarray:
        """v̂ = [v_R, v_Φ] in scaled units: the normalised mean of the samples (zeros before the first inference)."""
        if not self.has_estimate:
            return np.zeros(self.n_features + 1)
        return _normalise(self.samples.mean(axis=0))

    def prior_direction(self) -> np.ndarray:
        """The prior's mean direction in scaled units: what :meth:`direction` would be without evidence."""
        return _normalise(np.asarray(prior_mean(self.prior, self.n_features + 1)))

    def confidence(self) -> float:
        """(‖v̄‖ − r_0) / (1 − r_0) clipped to [0, 1]: 0 while the samples spread as the prior's (or no estimate yet),
        1 when they all agree."""
        if not self.has_estimate:
            return 0.0
        r0 = float(np.linalg.norm(prior_mean(self.prior, self.n_features + 1)))
        return float(np.clip((np.linalg.norm(self.samples.mean(axis=0)) - r0) / (1.0 - r0), 0.0, 1.0))

    def median_rationality(self) -> dict[str, float]:
        """The posterior median of β per kind of evidence (scaled units)."""
        if not self.has_estimate:
            return {}
        return {kind: float(np.exp(np.median(self.log_rationality[:, i]))) for i, kind in enumerate(EVIDENCE_KINDS)}

    def reward_weights(self, scale: float, direction: np.ndarray | None = None) -> np.ndarray:
        """Weights on raw per-step features, in task-reward units: ``scale · (v_Φ / s_Φ) · (s_R / v_R)``.

        :param direction: v in scaled units; default :meth:`direction`.
        Zeros before the first inference; features without a scale yet get 0.
        """
        direction = self.direction() if direction is None else np.asarray(direction)
        if direction[0] <= 0 or not np.isfinite(self.scales[0]):
            return np.zeros(self.n_features)
        return scale * np.nan_to_num(direction[1:] / self.scales[1:]) * self.scales[0] / direction[0]

    def raw_direction(self, direction: np.ndarray | None = None) -> np.ndarray:
        """The estimate (or ``direction``, in scaled units) as a unit vector of raw-feature weights, comparable with
        the true weights' direction."""
        weights = self.reward_weights(1.0, direction)
        norm = np.linalg.norm(weights)
        return weights / norm if norm > 0 else weights

    def shaping(self, scale: float, max_spread: float | None = 1.0) -> Shaping:
        """The robot's preference term: ``scale · confidence ·`` :meth:`reward_weights`, shrunk so that its per-episode
        standard deviation over the stored episodes is at most ``max_spread`` × the task return's (None: no bound)."""
        confidence = self.confidence()
        weights = confidence * self.reward_weights(scale)
        records = self.episode_records()
        raw_ratio = 0.0
        if len(records) > 1 and np.any(weights):
            task_spread = records[:, 0].std() or self.scales[0]
            raw_ratio = float((records[:, 1:] @ weights).std() / task_spread) if np.isfinite(task_spread) else 0.0
        ratio = raw_ratio
        if max_spread is not None and raw_ratio > max_spread:
            weights, ratio = weights * (max_spread / raw_ratio), max_spread
        return Shaping(weights, confidence, ratio, raw_ratio)

    def episode_records(self) -> np.ndarray:
        """Every distinct stored episode record (chosen ones and paired alternatives), ``(N, n + 1)``."""
        rows = [self.archive] + [e.chosen for e in self.evidence] + [e.alternatives.reshape(-1, self.n_features + 1)
                                                                     for e in self.evidence]
        return np.concatenate(rows) if rows else np.zeros((0, self.n_features + 1))

    def scaled(self, features: np.ndarray) -> np.ndarray:
        """Ψ / s, with 0 for dimensions that have no scale yet."""
        return np.nan_to_num(features / self.scales)

    # ----------------------------------------------------------------- evidence
    def fit_scales(self, records: np.ndarray) -> None:
        """Set the scale of every dimension that has none yet and varies over ``records`` (then frozen)."""
        records = self._check(np.asarray(records).reshape(-1, self.n_features + 1))
        spread = records.std(axis=0)
        unset = np.isnan(self.scales) & (spread > 0)
        self.scales[unset] = spread[unset]

    def add(self, chosen: np.ndarray, alternatives: np.ndarray, kind: str = "demonstration") -> None:
        """Store choices of the current round (and set missing scales from them); see :class:`Evidence`."""
        if kind not in EVIDENCE_KINDS:
            raise ValueError(f"unknown evidence kind {kind!r}; valid: {list(EVIDENCE_KINDS)}")
        chosen = self._check(chosen)
        alternatives = self._check_alternatives(alternatives, len(chosen))
        self.fit_scales(np.concatenate([chosen, alternatives.reshape(-1, self.n_features + 1)]))
        self.evidence.append(Evidence(kind, chosen, alternatives, self.n_updates))
        self._bound()

    def _bound(self) -> None:
        # a round that no longer counts goes, except the latest finished one (the spread bound of shaping() uses it)
        self.evidence = [e for e in self.evidence if len(e) and (self._round_weight(e.round) >= _NEGLIGIBLE_WEIGHT
                                                                 or e.round >= self.n_updates - 1)]
        excess = sum(len(e) for e in self.evidence) - self.evidence_size
        while excess > 0:
            oldest = self.evidence[0]
            if len(oldest) <= excess:
                excess -= len(oldest)
                self.evidence.pop(0)
            else:
                oldest.drop_oldest(excess)
                excess = 0

    def _round_weight(self, round_: int) -> float:
        if self.merge == "mixture":
            return 1.0 if round_ == self.n_updates else 0.0
        return float(self.merge_ratio ** (self.n_updates - round_))

    def _blocks(self, rounds: set[int] | None = None) -> list[_Block]:
        """The weighted evidence (only ``rounds`` if given), scaled and stacked by kind and alternatives shape."""
        groups: dict[tuple, list[tuple[Evidence, float]]] = {}
        for e in self.evidence:
            weight = 1.0 if rounds is not None else self._round_weight(e.round)
            if (rounds is not None and e.round not in rounds) or weight < _NEGLIGIBLE_WEIGHT:
                continue
            key = (e.kind, e.alternatives.shape[1]) if e.alternatives.ndim == 3 else (e.kind, id(e))
            groups.setdefault(key, []).append((e, weight))
        blocks = []
        for (kind, _), members in groups.items():
            chosen = np.concatenate([self.scaled(e.chosen) for e, _ in members]).astype(np.float32)
            first = members[0][0]
            alternatives = (np.concatenate([self.scaled(e.alternatives) for e, _ in members]) if first.alternatives.ndim == 3
                            else self.scaled(first.alternatives)).astype(np.float32)
            weights = np.concatenate([np.full(len(e), w) for e, w in members]).astype(np.float32)
            blocks.append(_Block(EVIDENCE_KINDS.index(kind), chosen, alternatives, weights))
        return blocks

    # ----------------------------------------------------------------- inference
    def resample(self, settings: SamplerSettings | None = None, warm: bool = False) -> tuple[float, float]:
        """Draw the posterior of the current round from the stored evidence; ``warm`` starts from the last samples
        (of this round's own posterior with ``"mixture"``).

        :return: (acceptance rate, seconds).
        """
        start_time = time.perf_counter()
        fixed = None if self.rationality == "inferred" else float(self.rationality)
        if self.merge == "mixture":
            start = self._fresh if warm else None
            v, log_beta, acceptance = sample_posterior(self._blocks({self.n_updates}), self.n_features + 1, self.rng,
                                                       settings or self.sampler, self.prior, fixed, start)
            self._fresh = (v, log_beta)
            merged = merge_samples(self._previous, np.column_stack([v, log_beta]), self.merge_ratio, self.rng)
            v, log_beta = merged[:, : self.n_features + 1], merged[:, self.n_features + 1:]
        else:
            start = (self.samples, self.log_rationality) if warm and self.has_estimate else None
            v, log_beta, acceptance = sample_posterior(self._blocks(), self.n_features + 1, self.rng,
                                                       settings or self.sampler, self.prior, fixed, start)
        self.samples, self.log_rationality = v, log_beta
        return acceptance, time.perf_counter() - start_time

    def finish_round(self, acceptance: float, seconds: float) -> InferenceReport:
        """Close the current round (its evidence ages by one) and report on the posterior."""
        latest = [e for e in self.evidence if e.round == self.n_updates]
        self.n_updates += 1
        self._bound()
        self._start_round()
        return InferenceReport(
            self.direction(), acceptance, float(1.0 - np.linalg.norm(self.samples.mean(axis=0))), self.confidence(),
            self.median_rationality(), sum(len(e) for e in latest),
            sum(int(np.prod(e.alternatives.shape[:-1])) for e in latest), sum(len(e) for e in self.evidence), seconds,
        )

    def _start_round(self) -> None:
        """The mixture's previous belief is the sample set as the round starts; this round has no posterior yet."""
        self._previous = np.column_stack([self.samples, self.log_rationality]) if self.has_estimate else None
        self._fresh: tuple[np.ndarray, np.ndarray] | None = None

    def update(self, episode_features: np.ndarray | None, alternatives: np.ndarray | None = None) -> InferenceReport | None:
        """Add the latest demonstrations (if any) against alternatives, resample and close the round.

        :param episode_features: the demonstrations, ``(D, n + 1)`` raw records [task return, Φ]; None: no new
            demonstrations (e.g. only query answers were added this round).
        :param alternatives: records of counterfactual episodes, ``(A, n + 1)`` shared by all demonstrations or
            ``(D, K, n + 1)``, K of each demonstration's own (paired, e.g. replays of its episode); None: use the
            archive of earlier demonstrations, then add these to it.
        :return: the report, or None when there is no evidence (in archive mode the first batch only sets scales
            and fills the archive).
        """
        if episode_features is not None:
            features = self._check(episode_features)
            if alternatives is not None:
                self.add(features, alternatives)
            else:
                self.fit_scales(features)
                if len(self.archive):
                    self.add(features, self.archive)
                self.archive = np.concatenate([self.archive, features])[-self.archive_size:]
        if not any(e.round == self.n_updates for e in self.evidence):
            return None
        return self.finish_round(*self.resample(warm=True))

    def query_information(self, first: np.ndarray, second: np.ndarray) -> np.ndarray:
        """Mutual information (bits) between the person's answer to "``first`` or ``second``?" and (v, β), over the
        samples (APReL's / Bıyık et al.'s "easy questions" criterion): H(p̄) − mean_m H(p_m).

        :param first: ``(P, n + 1)`` raw records; :param second: the same shape.
        """
        difference = self.scaled(np.asarray(first)) - self.scaled(np.asarray(second))  # (P, n + 1)
        thetas = np.exp(self.log_rationality[:, EVIDENCE_KINDS.index("answer")])[:, None] * self.samples
        p = 1.0 / (1.0 + np.exp(-np.clip(difference @ thetas.T, -50, 50)))  # (P, M)
        return _entropy(p.mean(axis=1)) - _entropy(p).mean(axis=1)

    # ----------------------------------------------------------------- checks
    def _check(self, episode_features: np.ndarray) -> np.ndarray:
        features = np.asarray(episode_features, dtype=np.float64)
        if features.ndim != 2 or features.shape[1] != self.n_features + 1 or len(features) == 0:
            raise ValueError(f"episode features must have shape (episodes > 0, 1 + {self.n_features}): "
                             f"[task return, features], got {features.shape}")
        if not np.all(np.isfinite(features)):
            raise ValueError("episode features must be finite")
        return features

    def _check_alternatives(self, alternatives: np.ndarray, n_chosen: int) -> np.ndarray:
        array = np.asarray(alternatives, dtype=np.float64)
        if array.ndim == 3:
            if array.shape[0] != n_chosen or array.shape[1] == 0:
                raise ValueError(f"paired alternatives must have shape ({n_chosen}, K > 0, 1 + {self.n_features}): "
                                 f"K per demonstration, got {array.shape}")
            return self._check(array.reshape(-1, array.shape[-1])).reshape(array.shape)
        return self._check(array)

    # ----------------------------------------------------------------- persistence (tensors, for SB3's zip)
    def state_dict(self) -> dict[str, th.Tensor]:
        """The posterior's state as tensors: samples, log β, scales, archive, every stored choice, counters, RNG."""
        rng_state = self.rng.bit_generator.state
        state = {
            "samples": th.as_tensor(self.samples),
            "log_rationality": th.as_tensor(self.log_rationality),
            "scales": th.as_tensor(self.scales),
            "archive": th.as_tensor(self.archive),
            "n_updates": th.tensor(self.n_updates),
            "n_evidence": th.tensor(len(self.evidence)),
            "rng_state": _words(rng_state["state"]["state"]),
            "rng_inc": _words(rng_state["state"]["inc"]),
        }
        for i, e in enumerate(self.evidence):
            state[f"evidence_{i}_chosen"] = th.as_tensor(e.chosen)
            state[f"evidence_{i}_alternatives"] = th.as_tensor(e.alternatives)
            state[f"evidence_{i}_meta"] = th.tensor([EVIDENCE_KINDS.index(e.kind), e.round])
        return state

    def load_state_dict(self, state: dict[str, th.Tensor], strict: bool = True) -> None:
        """Restore :meth:`state_dict` (``strict``: every key must be present)."""
        missing = {"samples", "log_rationality", "scales", "archive", "n_updates", "n_evidence", "rng_state",
                   "rng_inc"} - set(state)
        if strict and missing:
            raise ValueError(f"preference posterior state lacks {sorted(missing)}; models saved by sb3-humanaware 0.3.0 "
                             "or earlier lack the evidence and rationality and cannot be loaded: load such a model with "
                             "that version, or retrain")
        self.samples = state["samples"].double().numpy().copy()
        self.log_rationality = state["log_rationality"].double().numpy().copy()
        self.scales = state["scales"].double().numpy().copy()
        self.archive = state["archive"].double().numpy().copy()
        self.n_updates = int(state["n_updates"])
        self.evidence = []
        for i in range(int(state["n_evidence"])):
            kind, round_ = state[f"evidence_{i}_meta"].tolist()
            self.evidence.append(Evidence(EVIDENCE_KINDS[kind], state[f"evidence_{i}_chosen"].double().numpy().copy(),
                                          state[f"evidence_{i}_alternatives"].double().numpy().copy(), int(round_)))
        bit_state = self.rng.bit_generator.state
        bit_state["state"] = {"state": _integer(state["rng_state"]), "inc": _integer(state["rng_inc"])}
        self.rng.bit_generator.state = bit_state
        self._start_round()


def _entropy(p: np.ndarray) -> np.ndarray:
    p = np.clip(p, 1e-12, 1 - 1e-12)
    return -(p * np.log2(p) + (1 - p) * np.log2(1 - p))


def _words(value: int) -> th.Tensor:
    """A 128-bit integer (the PCG64 state) as four 32-bit words in an int64 tensor."""
    return th.tensor([(value >> (32 * i)) & 0xFFFFFFFF for i in range(4)], dtype=th.int64)


def _integer(words: th.Tensor) -> int:
    return sum(int(word) << (32 * i) for i, word in enumerate(words.tolist()))


def check_rationality(rationality: Any, name: str = "rationality") -> None:
    """``"inferred"`` or a finite number > 0; anything else is refused with a message naming what is allowed."""
    if rationality == "inferred":
        return
    if isinstance(rationality, bool) or not isinstance(rationality, (int, float)) or not np.isfinite(rationality) \
            or rationality <= 0:
        raise ValueError(f"{name} must be 'inferred' or a number > 0, got {rationality!r}")


# --------------------------------------------------------------------------------------------- queries
#: How query pairs are chosen.
QUERY_SELECTIONS = ("information", "random")


def ask_queries(
    posterior: PreferencePosterior,
    candidates: np.ndarray,
    oracle: PreferenceOracle,
    n_queries: int,
    selection: str = "information",
    rng: np.random.Generator | None = None,
    asked: set[tuple[int, int]] | None = None,
) -> int:
    """Ask the person up to ``n_queries`` pairwise questions about ``candidates`` and add each answer as evidence.

    Each query is the pair of candidate episodes with the most mutual information about (v, β) under the current
    samples (``selection="information"``) or a random pair (``"random"``); after each answer the posterior is
    refreshed (:data:`REFRESH_SAMPLER`, warm-started). Only the answer (a bit) comes back from ``oracle``.

    :param candidates: ``(N, n + 1)`` raw episode records.
    :param asked: pairs (indices into ``candidates``) not to ask again; updated in place.
    :return: the number of queries asked.
    """
    if selection not in QUERY_SELECTIONS:
        raise ValueError(f"unknown query selection {selection!r}; valid: {list(QUERY_SELECTIONS)}")
    candidates = posterior._check(candidates)
    rng = rng if rng is not None else posterior.rng
    asked = asked if asked is not None else set()
    first, second = np.triu_indices(len(candidates), k=1)
    differs = np.any(candidates[first] != candidates[second], axis=1)
    first, second = first[differs], second[differs]
    posterior.fit_scales(candidates)
    n_asked = 0
    for _ in range(n_queries):
        open_ = np.array([(i, j) not in asked for i, j in zip(first, second)], dtype=bool)
        if not open_.any():
            break
        if selection == "random":
            pick = rng.choice(np.flatnonzero(open_))
        else:
            if not posterior.has_estimate:
                posterior.resample(REFRESH_SAMPLER)
            score = np.where(open_, posterior.query_information(candidates[first], candidates[second]), -np.inf)
            best = np.flatnonzero(score == score.max())
            pick = rng.choice(best)
        i, j = int(first[pick]), int(second[pick])
        asked.add((i, j))
        prefers_first = oracle.answer(candidates[i], candidates[j])
        chosen, other = (i, j) if prefers_first else (j, i)
        posterior.add(candidates[chosen][None], candidates[other][None, None], kind="answer")
        n_asked += 1
        if selection == "information" and n_asked < n_queries:
            posterior.resample(REFRESH_SAMPLER, warm=True)
    return n_asked


# --------------------------------------------------------------------------------------------- the callback
#: The likelihood's alternative episodes for demonstrations (see :class:`UtilityInference`).
ALTERNATIVES = ("replay", "counterfactual", "archive")
#: The evidence the utility callback gathers: passive demonstrations, explicit answers, or both.
FEEDBACK = ("replay", "queries", "both")


def check_feedback(feedback: Any, queries_per_update: Any, query_budget: Any, query_rationality: Any,
                   query_selection: Any) -> None:
    """Validate the feedback settings (see :class:`UtilityInference`); errors name what is allowed."""
    if feedback not in FEEDBACK:
        raise ValueError(f"unknown feedback {feedback!r}; valid: {list(FEEDBACK)}")
    for name, value in (("queries_per_update", queries_per_update), ("query_budget", query_budget)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise ValueError(f"{name} must be an integer >= 0 (a number of queries), got {value!r}")
    if feedback != "replay" and (queries_per_update == 0 or query_budget == 0):
        raise ValueError(f"feedback={feedback!r} asks queries: queries_per_update and query_budget must be >= 1, "
                         f"got {queries_per_update} and {query_budget}")
    if isinstance(query_rationality, bool) or not isinstance(query_rationality, (int, float)) \
            or not np.isfinite(query_rationality) or query_rationality <= 0:
        raise ValueError(f"query_rationality (the simulated person's β per task-reward unit) must be a number > 0, "
                         f"got {query_rationality!r}")
    if query_selection not in QUERY_SELECTIONS:
        raise ValueError(f"unknown query_selection {query_selection!r}; valid: {list(QUERY_SELECTIONS)}")


def _step_record(info: dict[str, Any]) -> np.ndarray:
    """One step's share of an episode record [task return, Φ]: the task reward and the raw preference features."""
    return np.concatenate([[info["task_reward"]], info["preference_features"]])


class ReplayableEpisode(NamedTuple):
    """A finished training episode: its start (``episode_seed``), the robot's actions and its record [R, Φ]."""

    seed: int
    robot_actions: np.ndarray
    record: np.ndarray


def episode_record(env: gym.Env, model: BaseAlgorithm, seed: int, deterministic: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """One episode of ``model`` in a ``HumanInTheLoop`` env started with ``reset(seed=seed)``.

    :return: its record [R, Φ] and the robot's actions (as the env received them), for :func:`replay_record`.
    """
    observation, _ = env.reset(seed=seed)
    total, done, actions = 0.0, False, []
    while not done:
        action, _ = model.predict(observation, deterministic=deterministic)
        actions.append(action)
        observation, _, terminated, truncated, info = env.step(action)
        total = total + _step_record(info)
        done = terminated or truncated
    return np.asarray(total), np.stack(actions)


def replay_record(env: gym.Env, seed: int, robot_actions: np.ndarray) -> np.ndarray:
    """The record [R, Φ] of an episode replayed open loop: ``reset(seed=seed)``, then the given robot actions
    (with whatever person ``env`` holds), until the actions run out or the episode ends."""
    env.reset(seed=seed)
    total = 0.0
    for action in robot_actions:
        _, _, terminated, truncated, info = env.step(action)
        total = total + _step_record(info)
        if terminated or truncated:
            break
    return np.asarray(total)


class UtilityInference(BaseCallback):
    """Infer the person's preference weights from the training episodes and set the robot's estimated reward.

    Per step it sums each env's ``info["task_reward"]`` and raw ``info["preference_features"]`` into the
    episode's record [R, Φ]. Every ``model.utility_interval`` rollouts, at the rollout's end, it gathers one round
    of evidence into ``model.utility`` (a :class:`PreferencePosterior`) and resamples it. ``feedback``
    (default ``model.feedback``) says which evidence:

    - ``"replay"`` (passive, the paper's interaction-only inference): demonstrations against alternatives chosen
      by ``model.alternatives``:

      - ``"replay"`` (paired counterfactuals): the latest ``model.counterfactual_episodes`` training episodes, each
        replayed in a copy of the training env from the same start (its ``episode_seed``) with the same robot
        actions but a person who holds still: that replay is the demonstration's own alternative;
      - ``"counterfactual"``: all episodes finished since the last update against ``model.counterfactual_episodes``
        new episodes of the current robot with a still person (unpaired);
      - ``"archive"``: all episodes finished since the last update against the archive of earlier ones.

    - ``"queries"`` (**explicit feedback**): up to ``model.queries_per_update`` pairwise questions per round, at
      most ``model.query_budget`` in the run, about the latest ``model.query_candidates`` training episodes,
      chosen by ``model.query_selection`` (:func:`ask_queries`) and answered by the simulated person
      (:class:`~sb3_humanaware.oracle.PreferenceOracle`, Boltzmann-rational on its own return with
      ``model.query_rationality``); only the answer reaches the posterior.
    - ``"both"``: both, in one posterior.

    At training start (so a loaded or resumed model trains with its estimate from the first step) and after every
    rollout it sends the training envs ``set_preference_estimate(w, gate)``: w = :meth:`PreferencePosterior.shaping`
    (``model.preference_scale``, the posterior's confidence, the spread bound ``model.preference_max_spread``) and the
    gate = the success rate of the last ``model.success_gate_episodes`` training episodes (0 turns the term off).

    Logs ``utility/w_<feature>`` (the estimate as unit raw-feature weights), ``utility/gate``,
    ``utility/confidence``, ``utility/term_spread`` (the term's per-episode spread over the task return's),
    ``utility/rationality_<kind>``, ``utility/queries`` (answers so far, explicit feedback),
    ``utility/evidence``, ``utility/acceptance``, ``utility/spread``, ``utility/seconds`` and, for evaluation
    only, ``utility/cos_true`` = cos(ŵ, w_true) with the true weights read from the envs (they never enter the
    posterior) and ``utility/cos_true_prior_mean``, the same for the prior's mean under the same scales.

    :param feedback: ``"replay"``, ``"queries"`` or ``"both"``; default the model's ``feedback``.
    """

    def __init__(self, feedback: str | None = None, verbose: int = 0) -> None:
        super().__init__(verbose)
        if feedback is not None and feedback not in FEEDBACK:
            raise ValueError(f"unknown feedback {feedback!r}; valid: {list(FEEDBACK)}")
        self.feedback = feedback
        self.running: np.ndarray | None = None
        self.counterfactual_env: gym.Env | None = None
        self.replayable: deque[ReplayableEpisode] = deque()
        self.oracle: PreferenceOracle | None = None

    @property
    def demonstrations(self) -> bool:
        return self.feedback in ("replay", "both")

    @property
    def queries(self) -> bool:
        return self.feedback in ("queries", "both")

    def _init_callback(self) -> None:
        model = self.model
        self.feedback = self.feedback or model.feedback
        n_envs = self.training_env.num_envs
        self.running = np.zeros((n_envs, model.utility.n_features + 1))
        self.true_weights = np.asarray(self.training_env.env_method("true_preference_weights", indices=[0])[0])
        if self.demonstrations and model.alternatives != "archive" and self.counterfactual_env is None:
            self.counterfactual_env = self._make_counterfactual_env()
        if self.queries and self.oracle is None:
            self.oracle = PreferenceOracle.from_env(self.training_env, model.query_rationality, model.seed)
        self.rng = np.random.default_rng(model.seed)
        self.replayable = deque(maxlen=model.counterfactual_episodes)
        self.recent: deque[np.ndarray] = deque(maxlen=model.query_candidates)
        self.actions: list[list[np.ndarray]] = [[] for _ in range(n_envs)]
        # an episode is replayable only if it started inside this learn() call (all its actions were seen)
        self.whole = np.full(n_envs, model.num_timesteps == 0)

    def _make_counterfactual_env(self) -> gym.Env:
        spec = self.training_env.get_attr("spec", indices=[0])[0]
        if spec is None:
            raise ValueError("replayed and counterfactual alternatives need a registered training env (env.spec); "
                             "use alternatives='archive' or feedback='queries' for unregistered envs")
        layout = self.training_env.get_attr("layout", indices=[0])[0]
        spec = dataclasses.replace(spec, additional_wrappers=())  # the two-agent env as registered (no wrappers)
        env = HumanInTheLoop(gym.make(spec), human="still", reward_mode="misaligned", history_length=layout.history_length)
        return normalized(env, self.model.get_vec_normalize_env())  # the robot acts on what it trains on

    def _counterfactual_features(self) -> np.ndarray:
        """Records [R, Φ] of episodes by the current robot policy with a person who holds still."""
        assert self.counterfactual_env is not None
        seeds = self.rng.integers(2**31, size=self.model.counterfactual_episodes)
        return np.stack([episode_record(self.counterfactual_env, self.model, int(seed))[0] for seed in seeds])

    def _on_training_start(self) -> None:
        self._push_estimate()  # a loaded or resumed model's first rollout already sees its estimate

    def _on_training_end(self) -> None:
        if self.counterfactual_env is not None:
            self.counterfactual_env.close()
            self.counterfactual_env = None

    def _on_step(self) -> bool:
        assert self.running is not None
        model = self.model
        replay = self.demonstrations and model.alternatives == "replay"
        for i, (info, done) in enumerate(zip(self.locals["infos"], self.locals["dones"])):
            self.running[i] += _step_record(info)
            if replay:
                self.actions[i].append(np.array(self.locals["clipped_actions"][i], dtype=np.float32))
            if done:
                if self.queries:
                    self.recent.append(self.running[i].copy())
                if self.demonstrations and not replay:  # replay mode keeps its demonstrations in the replay queue
                    model.utility_episodes.append(self.running[i].tolist())
                elif replay and self.whole[i]:
                    self.replayable.append(ReplayableEpisode(int(info["episode_seed"]), np.stack(self.actions[i]),
                                                             self.running[i].copy()))
                self.running[i] = 0.0
                self.actions[i] = []
                self.whole[i] = True
                model.recent_successes.append(float(info["success"]))
                del model.recent_successes[: -model.success_gate_episodes]
        return True

    def _ask(self) -> int:
        """This round's queries about the recent episodes (within the budgets); returns how many were asked."""
        model = self.model
        left = min(model.queries_per_update, model.query_budget - model.queries_asked)
        if left <= 0 or len(self.recent) < 2:
            return 0
        assert self.oracle is not None
        asked = ask_queries(model.utility, np.stack(self.recent), self.oracle, left, model.query_selection, self.rng)
        model.queries_asked += asked
        return asked

    def _demonstrate(self) -> tuple[np.ndarray, np.ndarray | None] | None:
        """This round's demonstrations and their alternatives (None: nothing to add yet)."""
        episodes = self.model.utility_episodes
        if self.model.alternatives == "replay":
            if not self.replayable:
                return None
            assert self.counterfactual_env is not None
            demonstrations = np.stack([episode.record for episode in self.replayable])
            replays = np.stack([replay_record(self.counterfactual_env, e.seed, e.robot_actions) for e in self.replayable])
            self.replayable.clear()
            return demonstrations, replays[:, None]
        if len(episodes) < 2:
            return None
        alternatives = self._counterfactual_features() if self.model.alternatives == "counterfactual" else None
        demonstrations = np.asarray(episodes)
        episodes.clear()
        return demonstrations, alternatives

    def _on_rollout_end(self) -> None:
        if rollout_index(self.model) % self.model.utility_interval == 0:
            asked = self._ask() if self.queries else 0
            demonstrated = self._demonstrate() if self.demonstrations else None
            report = None
            if demonstrated or asked:
                report = self.model.utility.update(*demonstrated) if demonstrated else self.model.utility.update(None)
            if self.queries:
                self.logger.record("utility/queries", self.model.queries_asked)
                self.logger.record("utility/queries_this_update", asked)
            if report is not None:
                self.logger.record("utility/acceptance", report.acceptance)
                self.logger.record("utility/spread", report.spread)
                self.logger.record("utility/seconds", report.seconds)
                self.logger.record("utility/evidence", report.n_evidence)
                self.logger.record("utility/task_component", float(report.direction[0]))
                for kind, beta in report.rationality.items():
                    self.logger.record(f"utility/rationality_{kind}", beta)
        self._push_estimate()
        self._log_estimate()

    def _push_estimate(self) -> None:
        """Send the shaping weights and the success gate to the training envs (and keep them on the model)."""
        model = self.model
        shaping = model.utility.shaping(model.preference_scale, model.preference_max_spread)
        gate = float(np.mean(model.recent_successes)) if model.recent_successes else 0.0
        self.training_env.env_method("set_preference_estimate", shaping.weights, gate)
        model.success_gate = gate
        self.logger.record("utility/gate", gate)
        self.logger.record("utility/confidence", shaping.confidence)
        self.logger.record("utility/term_spread", shaping.spread_ratio)

    def _log_estimate(self) -> None:
        utility = self.model.utility
        if not utility.has_estimate:
            return
        estimate = utility.raw_direction()
        for name, value in zip(self.model.preference_feature_names, estimate):
            self.logger.record(f"utility/w_{name}", float(value))
        norm = np.linalg.norm(self.true_weights)
        if norm > 0:  # evaluation only; beside it the prior's mean, i.e. what the estimate is without evidence
            self.logger.record("utility/cos_true", float(estimate @ self.true_weights / norm))
            prior = utility.raw_direction(utility.prior_direction())
            self.logger.record("utility/cos_true_prior_mean", float(prior @ self.true_weights / norm))


def synthetic_demonstrations(
    true_weights: np.ndarray,
    scales: np.ndarray,
    n_demonstrations: int,
    n_alternatives: int,
    rationality: float,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """Episodes of a Boltzmann-rational person with known raw weights, inside the posterior's own model family.

    Candidate episodes have a task return R = s_R·z_0 and raw features Φ = −s_Φ ⊙ |z| (z standard normal);
    the person picks each demonstration from the candidates with probability ∝ exp(β · v·Ψ̃), v the unit
    direction of its utility R + w·Φ in scaled units (∝ [s_R, w ⊙ s_Φ]). (An independent generator outside
    the family is ``benchmarks/utility_synthetic.py``.)

    :param scales: ``[s_R, s_Φ…]``.
    :return: (demonstrations ``(D, n + 1)``, alternatives ``(A, n + 1)``), raw records [task return, Φ].
    """
    z = rng.standard_normal((n_alternatives, len(scales)))
    candidates = np.column_stack([scales[0] * z[:, 0], -scales[1:] * np.abs(z[:, 1:])])
    direction = _normalise(np.concatenate([[scales[0]], np.asarray(true_weights) * scales[1:]]))
    utility = rationality * (candidates / scales) @ direction
    probability = np.exp(utility - utility.max())
    probability /= probability.sum()
    chosen = rng.choice(n_alternatives, size=n_demonstrations, p=probability)
    return candidates[chosen], candidates
