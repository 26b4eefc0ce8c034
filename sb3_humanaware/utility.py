"""The utility module: a posterior over the person's preference weights, inferred from episodes alone.

**Data.** One record per episode, Ψ(ξ) = [R(ξ), Φ(ξ)]: the episode's task return R (the task reward is
shared by robot and person and known to the robot) and Φ = Σ_t φ_t, the five raw per-step preference
features of ``info["preference_features"]`` (all ≤ 0). Each dimension is divided by a scale s_i, the
standard deviation over the first batch of episodes in which it varies, then frozen: β means the same all
run long and no feature dominates by its units (Newtons against particle counts).

**Likelihood** (the contrastive DemPref / MaxEnt form, method.md §6.4 b). The person's utility is its own
reward, task + preference, R + w·Φ, so in scaled units it is Boltzmann-rational along a unit direction
v = [v_R, v_Φ] ∝ [s_R, w ⊙ s_Φ] with v_R > 0::

    log p(D | v) = Σ_{ξ ∈ D} [ β·v·Ψ̃(ξ) − log Σ_{ξ' ∈ A ∪ {ξ}} exp(β·v·Ψ̃(ξ')) ],   Ψ̃ = Ψ / s

The task dimension matters: a person who moves towards the spoon gets more food *and* more
particle-velocity penalty; without R in the model that trade reads as "the person likes the penalty".
It also fixes the scale: w = (v_Φ / s_Φ) · (s_R / v_R), in task-reward units.

- demonstrations D and alternatives A, one of three designs (``UtilityInference`` in callbacks.py; the
  posterior accepts A shared by all demonstrations, ``(A, n+1)``, or paired, ``(D, K, n+1)``: K of each
  demonstration's own, each demonstration then contrasted with its own alternatives only):

  - ``"replay"`` (default, paired): D = the latest training episodes; each one's alternative is the same episode
    replayed from its start (its seed) with the same robot actions but a person who holds still. The person's
    motion is then the only difference, and the robot's noise and the episode's start cancel exactly in the
    contrast (method.md §7.3's "paired seeds").
  - ``"counterfactual"``: D = all episodes since the last inference; A = new episodes of the *same robot policy*
    with a person who does not move, from other starts and with other robot noise (unpaired: the same idea,
    with much more noise per contrast).
  - ``"archive"``: A = the last ``archive_size`` *earlier* training episodes. The person is a learner, so what
    it does now is what it chose over what it did before. Cheaper, but confounded: the robot learns at the
    same time and moves the same features.

  Either way the contrast cancels the features' common offset (all are ≤ 0), which made the unnormalised
  DemPref term favour "the person likes penalties"; no abs() is needed.

**Prior and sampler.** Uniform on the part of the sphere allowed by ``prior``: ``"nonnegative"`` (default)
v ≥ 0 in every dimension — every feature is a cost (φ ≤ 0) that the person may weigh from 0 up, never
enjoy, and the task is valued; ``"half"`` only v_R > 0 (weights of either sign). Metropolis–Hastings in NumPy with several vectorised
chains, a Gaussian step renormalised onto the sphere (symmetric), the step size tuned during burn-in
towards 30 % acceptance, then thinning. ŵ = the normalised mean of the samples.

**Progressive merging** with merge ratio γ (the weight on the previous belief): the new sample set is a
*mixture* — round(γ·N) samples drawn without replacement from the previous merged set and the rest from
the new posterior — i.e. p_k = γ·p_{k−1} + (1−γ)·q_k. γ = 0 keeps only the latest posterior. (The authors'
code averaged samples row by row with α on the *new* samples; its α corresponds to 1 − γ here, but a
row-wise average is not a mixture.)

**Reward.** The robot's estimated preference weights on raw per-step features are
``scale · (v_Φ / s_Φ) · (s_R / v_R)`` (:meth:`PreferencePosterior.reward_weights`), in task-reward units;
``scale`` (default 1) remains a hyperparameter to strengthen or soften the term. The true weights never
enter this module.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import torch as th


def log_likelihood(directions: np.ndarray, demonstrations: np.ndarray, alternatives: np.ndarray, rationality: float) -> np.ndarray:
    """Contrastive demonstration log-likelihood of each direction.

    :param directions: ``(C, n)`` candidate unit directions (one per chain).
    :param demonstrations: ``(D, n)`` scaled episode features Φ̃ of the demonstrations.
    :param alternatives: scaled episode features of the alternatives: ``(A, n)``, one set shared by every
        demonstration, or ``(D, K, n)``, K alternatives of each demonstration's own (paired counterfactuals).
    :param rationality: β.
    :return: ``(C,)`` log-likelihoods.
    """
    directions = directions.astype(demonstrations.dtype, copy=False)
    demo = rationality * demonstrations @ directions.T  # (D, C)
    alt = rationality * alternatives @ directions.T  # (A, C) or (D, K, C)
    alt_max = alt.max(axis=-2, keepdims=True)
    log_sum_alt = (alt_max + np.log(np.exp(alt - alt_max).sum(axis=-2, keepdims=True)))[..., 0, :]  # (C,) or (D, C)
    return (demo - np.logaddexp(log_sum_alt, demo)).sum(axis=0)


def _normalise(vectors: np.ndarray) -> np.ndarray:
    return vectors / np.linalg.norm(vectors, axis=-1, keepdims=True)


@dataclass(frozen=True)
class SamplerSettings:
    """Metropolis–Hastings on the sphere: ``n_chains`` chains, ``burn_in`` steps, then ``n_samples`` kept in all,
    every ``thin``-th step; ``proposal_std`` is the initial Gaussian step (tuned during burn-in)."""

    n_samples: int = 2000
    n_chains: int = 40
    burn_in: int = 300
    thin: int = 10
    proposal_std: float = 0.1


def sample_sphere_posterior(
    demonstrations: np.ndarray,
    alternatives: np.ndarray,
    rationality: float,
    rng: np.random.Generator,
    settings: SamplerSettings = SamplerSettings(),
    prior: str = "nonnegative",
) -> tuple[np.ndarray, float]:
    """Samples of v from the contrastive likelihood with a uniform prior on the half sphere v_0 > 0 (``prior="half"``)
    or on its non-negative part (``prior="nonnegative"``).

    :return: ``(n_samples, n)`` unit samples and the post-burn-in acceptance rate.
    """
    n = demonstrations.shape[1]
    demonstrations, alternatives = demonstrations.astype(np.float32), alternatives.astype(np.float32)  # 2x faster
    chains = _normalise(rng.standard_normal((settings.n_chains, n)))
    allowed = _PRIORS[prior]
    chains = np.abs(chains) if prior == "nonnegative" else np.column_stack([np.abs(chains[:, 0]), chains[:, 1:]])
    density = log_likelihood(chains, demonstrations, alternatives, rationality)
    step = np.full((settings.n_chains, 1), settings.proposal_std)
    per_chain = -(-settings.n_samples // settings.n_chains)
    kept, accepted, proposed = [], 0, 0
    for i in range(settings.burn_in + per_chain * settings.thin):
        proposal = _normalise(chains + step * rng.standard_normal(chains.shape))
        proposal_density = np.where(allowed(proposal), log_likelihood(proposal, demonstrations, alternatives, rationality),
                                    -np.inf)
        accept = np.log(rng.random(settings.n_chains)) < proposal_density - density
        chains[accept], density[accept] = proposal[accept], proposal_density[accept]
        if i < settings.burn_in:
            step *= np.exp(np.where(accept, 0.7, -0.3)[:, None] * 0.05)  # drifts to ~30 % acceptance
            continue
        accepted, proposed = accepted + int(accept.sum()), proposed + settings.n_chains
        if (i - settings.burn_in) % settings.thin == settings.thin - 1:
            kept.append(chains.copy())
    samples = np.concatenate(kept)[: settings.n_samples]
    return samples, accepted / max(proposed, 1)


_PRIORS = {
    "nonnegative": lambda v: np.all(v >= 0, axis=1) & (v[:, 0] > 0),
    "half": lambda v: v[:, 0] > 0,
}
PRIORS = tuple(_PRIORS)


def merge_samples(previous: np.ndarray | None, new: np.ndarray, merge_ratio: float, rng: np.random.Generator) -> np.ndarray:
    """Mixture merge: round(γ·N) samples of ``previous`` (without replacement) and the rest from ``new``."""
    if previous is None or len(previous) == 0 or merge_ratio == 0.0:
        return new
    n_old = int(round(merge_ratio * len(new)))
    old = previous[rng.choice(len(previous), size=min(n_old, len(previous)), replace=False)]
    fresh = new[rng.choice(len(new), size=len(new) - len(old), replace=False)]
    return np.concatenate([old, fresh])


@dataclass(frozen=True)
class InferenceReport:
    """One inference: the new estimate (unit, scaled units), acceptance, spread = 1 − ‖mean of samples‖ (0: certain)."""

    direction: np.ndarray
    acceptance: float
    spread: float
    n_demonstrations: int
    n_alternatives: int
    seconds: float


class PreferencePosterior:
    """The posterior over the person's utility direction, updated from batches of episode records.

    Episode records are rows ``[task return, Φ_1, …, Φ_n]`` (raw).

    :param n_features: number of preference features n.
    :param rationality: β of the Boltzmann-rational person.
    :param merge_ratio: γ, the weight on the previous belief (0 … 1).
    :param archive_size: how many earlier episodes serve as alternatives in archive mode.
    :param prior: ``"nonnegative"`` (weights ≥ 0) or ``"half"`` (any sign; the task weight > 0).
    :param sampler: MCMC settings.
    :param seed: seed of the sampler's and the merge's random numbers.
    """

    def __init__(
        self,
        n_features: int,
        rationality: float = 1.0,
        merge_ratio: float = 0.3,
        archive_size: int = 300,
        prior: str = "nonnegative",
        sampler: SamplerSettings = SamplerSettings(),
        seed: int | None = None,
    ) -> None:
        if prior not in _PRIORS:
            raise ValueError(f"unknown prior {prior!r}; valid: {list(_PRIORS)}")
        if not 0.0 <= merge_ratio <= 1.0:
            raise ValueError(f"merge_ratio must be in [0, 1] (the weight on the previous belief), got {merge_ratio}")
        if rationality <= 0:
            raise ValueError(f"rationality must be > 0, got {rationality}")
        if archive_size < 1:
            raise ValueError(f"archive_size must be >= 1, got {archive_size}")
        self.n_features = n_features
        self.rationality = rationality
        self.merge_ratio = merge_ratio
        self.archive_size = archive_size
        self.prior = prior
        self.sampler = sampler
        self.rng = np.random.default_rng(seed)
        self.scales = np.full(n_features + 1, np.nan)
        self.archive = np.zeros((0, n_features + 1))
        self.samples = np.zeros((0, n_features + 1))
        self.n_updates = 0

    @property
    def has_estimate(self) -> bool:
        return len(self.samples) > 0

    def direction(self) -> np.ndarray:
        """v̂ = [v_R, v_Φ] in scaled units: the normalised mean of the samples (zeros before the first inference)."""
        if not self.has_estimate:
            return np.zeros(self.n_features + 1)
        return _normalise(self.samples.mean(axis=0))

    def prior_direction(self) -> np.ndarray:
        """The prior's mean direction in scaled units (by symmetry: all ones for ``"nonnegative"``, the task axis
        for ``"half"``): what :meth:`direction` would be without evidence."""
        if self.prior == "nonnegative":
            return _normalise(np.ones(self.n_features + 1))
        return np.eye(self.n_features + 1)[0]

    def reward_weights(self, scale: float, direction: np.ndarray | None = None) -> np.ndarray:
        """Weights ŵ on raw per-step features, in task-reward units: ``scale · (v_Φ / s_Φ) · (s_R / v_R)``.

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

    def scaled(self, features: np.ndarray) -> np.ndarray:
        """Ψ / s, with 0 for dimensions that have no scale yet."""
        return np.nan_to_num(features / self.scales)

    def update(self, episode_features: np.ndarray, alternatives: np.ndarray | None = None) -> InferenceReport | None:
        """Infer from the latest episodes against alternatives, and merge.

        :param episode_features: the demonstrations, ``(D, n + 1)`` raw records [task return, Φ].
        :param alternatives: records of counterfactual episodes, ``(A, n + 1)`` shared by all demonstrations or
            ``(D, K, n + 1)``, K of each demonstration's own (paired, e.g. replays of its episode); None: use the
            archive of earlier demonstrations, then add these to it.
        :return: the report, or None when there were no alternatives yet (in archive mode the first batch only
            sets scales and fills the archive).
        """
        features = self._check(episode_features)
        candidates = self._check_alternatives(alternatives, len(features)) if alternatives is not None else self.archive
        pooled = np.concatenate([features, candidates.reshape(-1, self.n_features + 1)])
        spread = pooled.std(axis=0)
        unset = np.isnan(self.scales) & (spread > 0)
        self.scales[unset] = spread[unset]
        report = None
        if len(candidates):
            start = time.perf_counter()
            new, acceptance = sample_sphere_posterior(
                self.scaled(features), self.scaled(candidates), self.rationality, self.rng, self.sampler, self.prior
            )
            self.samples = merge_samples(self.samples, new, self.merge_ratio, self.rng)
            self.n_updates += 1
            report = InferenceReport(
                self.direction(), acceptance, float(1.0 - np.linalg.norm(self.samples.mean(axis=0))),
                len(features), int(np.prod(candidates.shape[:-1])), time.perf_counter() - start,
            )
        if alternatives is None:
            self.archive = np.concatenate([self.archive, features])[-self.archive_size:]
        return report

    def _check(self, episode_features: np.ndarray) -> np.ndarray:
        features = np.asarray(episode_features, dtype=np.float64)
        if features.ndim != 2 or features.shape[1] != self.n_features + 1 or len(features) == 0:
            raise ValueError(f"episode features must have shape (episodes > 0, 1 + {self.n_features}): "
                             f"[task return, features], got {features.shape}")
        if not np.all(np.isfinite(features)):
            raise ValueError("episode features must be finite")
        return features

    def _check_alternatives(self, alternatives: np.ndarray, n_demonstrations: int) -> np.ndarray:
        array = np.asarray(alternatives, dtype=np.float64)
        if array.ndim == 3:
            if array.shape[0] != n_demonstrations or array.shape[1] == 0:
                raise ValueError(f"paired alternatives must have shape ({n_demonstrations}, K > 0, 1 + {self.n_features}): "
                                 f"K per demonstration, got {array.shape}")
            return self._check(array.reshape(-1, array.shape[-1])).reshape(array.shape)
        return self._check(array)

    # ----------------------------------------------------------------- persistence (tensors, for SB3's zip)
    def state_dict(self) -> dict[str, th.Tensor]:
        """The posterior's state as tensors (samples, scales, archive, counters, the RNG state)."""
        rng_state = self.rng.bit_generator.state
        return {
            "samples": th.as_tensor(self.samples),
            "scales": th.as_tensor(self.scales),
            "archive": th.as_tensor(self.archive),
            "n_updates": th.tensor(self.n_updates),
            "rng_state": _words(rng_state["state"]["state"]),
            "rng_inc": _words(rng_state["state"]["inc"]),
        }

    def load_state_dict(self, state: dict[str, th.Tensor], strict: bool = True) -> None:
        """Restore :meth:`state_dict` (``strict``: every key must be present)."""
        missing = {"samples", "scales", "archive", "n_updates", "rng_state", "rng_inc"} - set(state)
        if strict and missing:
            raise KeyError(f"preference posterior state lacks {sorted(missing)}")
        self.samples = state["samples"].double().numpy().copy()
        self.scales = state["scales"].double().numpy().copy()
        self.archive = state["archive"].double().numpy().copy()
        self.n_updates = int(state["n_updates"])
        bit_state = self.rng.bit_generator.state
        bit_state["state"] = {"state": _integer(state["rng_state"]), "inc": _integer(state["rng_inc"])}
        self.rng.bit_generator.state = bit_state


def _words(value: int) -> th.Tensor:
    """A 128-bit integer (the PCG64 state) as four 32-bit words in an int64 tensor."""
    return th.tensor([(value >> (32 * i)) & 0xFFFFFFFF for i in range(4)], dtype=th.int64)


def _integer(words: th.Tensor) -> int:
    return sum(int(word) << (32 * i) for i, word in enumerate(words.tolist()))


def synthetic_demonstrations(
    true_weights: np.ndarray,
    scales: np.ndarray,
    n_demonstrations: int,
    n_alternatives: int,
    rationality: float,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """Episodes of a Boltzmann-rational person with known raw weights, for testing the inference.

    Candidate episodes have a task return R = s_R·z_0 and raw features Φ = −s_Φ ⊙ |z| (z standard normal);
    the person picks each demonstration from the candidates with probability ∝ exp(β · v·Ψ̃), v the unit
    direction of its utility R + w·Φ in scaled units (∝ [s_R, w ⊙ s_Φ]).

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
