"""The utility module's belief: one posterior over the person's preference weights and rationality.

**Data.** Episode records Ψ = [R, Φ] and the choices among them (:mod:`~sb3_humanaware.humanaware_ppo.utility.evidence`).
Each dimension is divided by a scale s_i, the standard
deviation over the first evidence in which it varies, then frozen: the likelihood means the same all run
long and no feature dominates by its units (Newtons against particle counts).

**Likelihood** (contrastive DemPref / MaxEnt; for an answer it is Bradley–Terry; :mod:`~sb3_humanaware.humanaware_ppo.utility.sampler`). The
person's utility is its own reward, R + w·Φ, so in scaled units it is Boltzmann-rational along a unit
direction v = [v_R, v_Φ] ∝ [s_R, w ⊙ s_Φ] with v_R > 0, with a rationality β_k per kind of evidence::

    log p(choice | v, β) = θ·Ψ̃(chosen) − log Σ_{ξ' ∈ {chosen} ∪ A} exp(θ·Ψ̃(ξ')),   θ = β_k·v,  Ψ̃ = Ψ / s

**Rationality is inferred** (``rationality="inferred"``, default): the sampler draws the unnormalised
θ = β·v as (v, log β_k) with a log-normal prior on each β_k (:data:`~sb3_humanaware.humanaware_ppo.utility.sampler.RATIONALITY_PRIOR`), so sharp choosers
give sharp posteriors and noisy ones flat posteriors. A number fixes β for both kinds.

**Prior on v.** Uniform on the part of the sphere allowed by ``prior``: ``"nonnegative"`` (default) v ≥ 0 —
every feature is a cost (φ ≤ 0) the person may weigh from 0 up, never enjoy, and the task is valued;
``"half"``: only v_R > 0.

**Merging** with the merge ratio γ (``merge_ratio``), the weight on the previous belief, two ways:

- ``merge="power"`` (default): one posterior over *all* stored evidence, each round's log-likelihood
  weighted by γ^(age in rounds)::

      log p_k(v, β) = log p_0(v, β) + Σ_{j ≤ k} γ^(k−j) ℓ_j(v, β),

  i.e. p_k ∝ p_{k−1}^γ · L_k. γ = 1 (default) is exact Bayesian accumulation (no forgetting); γ < 1 forgets
  exponentially; γ = 0 keeps only the latest round.
- ``merge="mixture"``: each round's posterior q_k from that round's evidence alone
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
the task return's. The true weights never enter the posterior: the update step
(:mod:`~sb3_humanaware.humanaware_ppo.utility.update`) reads them only to log ``utility/cos_true``, and the
person's side (:mod:`sb3_humanaware.common.oracle`) reads them from the env to answer queries, returning one bit
per answer.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import torch as th

from sb3_humanaware.humanaware_ppo.settings import UtilitySettings
from sb3_humanaware.humanaware_ppo.utility.evidence import Evidence
from sb3_humanaware.humanaware_ppo.utility.sampler import (
    EVIDENCE_KINDS,
    Block,
    SamplerSettings,
    merge_samples,
    normalise,
    prior_mean,
    sample_posterior,
)

#: A round whose weight γ^age falls below this no longer counts and is dropped.
_NEGLIGIBLE_WEIGHT = 1e-6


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
        (β fixed for every kind).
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
        UtilitySettings(rationality=rationality, merge=merge, merge_ratio=merge_ratio, archive_size=archive_size,
                        evidence_size=evidence_size, prior=prior)  # validates them (one place for the method's options)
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
        return normalise(self.samples.mean(axis=0))

    def prior_direction(self) -> np.ndarray:
        """The prior's mean direction in scaled units: what :meth:`direction` would be without evidence."""
        return normalise(np.asarray(prior_mean(self.prior, self.n_features + 1)))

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
        records = self.check_records(np.asarray(records).reshape(-1, self.n_features + 1))
        spread = records.std(axis=0)
        unset = np.isnan(self.scales) & (spread > 0)
        self.scales[unset] = spread[unset]

    def add(self, chosen: np.ndarray, alternatives: np.ndarray, kind: str = "demonstration") -> None:
        """Store choices of the current round (and set missing scales from them); see :class:`Evidence`."""
        if kind not in EVIDENCE_KINDS:
            raise ValueError(f"unknown evidence kind {kind!r}; valid: {list(EVIDENCE_KINDS)}")
        chosen = self.check_records(chosen)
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

    def _blocks(self, rounds: set[int] | None = None) -> list[Block]:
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
            blocks.append(Block(EVIDENCE_KINDS.index(kind), chosen, alternatives, weights))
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
            features = self.check_records(episode_features)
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

    # ----------------------------------------------------------------- checks
    def check_records(self, episode_features: np.ndarray) -> np.ndarray:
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
            return self.check_records(array.reshape(-1, array.shape[-1])).reshape(array.shape)
        return self.check_records(array)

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
            raise ValueError(f"preference posterior state lacks {sorted(missing)}: it was not saved by "
                             "PreferencePosterior.state_dict()")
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


def _words(value: int) -> th.Tensor:
    """A 128-bit integer (the PCG64 state) as four 32-bit words in an int64 tensor."""
    return th.tensor([(value >> (32 * i)) & 0xFFFFFFFF for i in range(4)], dtype=th.int64)


def _integer(words: th.Tensor) -> int:
    return sum(int(word) << (32 * i) for i, word in enumerate(words.tolist()))
