"""The posterior's likelihood and sampler: contrastive choice likelihoods, the prior, Metropolis–Hastings.

A choice is a chosen episode record against alternatives; in scaled units its log-likelihood is
θ·Ψ̃(chosen) − log Σ_{ξ' ∈ {chosen} ∪ A} exp(θ·Ψ̃(ξ')), θ = β·v (contrastive DemPref / MaxEnt; for an answer it is
Bradley–Terry). :func:`sample_posterior` draws (v, log β_k) on the unit sphere × log β, with the prior's support
(:data:`PRIOR_SUPPORT`) and a log-normal prior on each β_k (:data:`RATIONALITY_PRIOR`).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import NamedTuple, Sequence

import numpy as np

#: Kinds of evidence; each has its own rationality β.
EVIDENCE_KINDS = ("demonstration", "answer")
#: Log-normal prior on each β (in scaled units): (median, standard deviation of log β).
RATIONALITY_PRIOR = (3.0, 1.5)
_PRIOR_DRAWS = 200_000


def normalise(vectors: np.ndarray) -> np.ndarray:
    """Each row divided by its length."""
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

#: Where each prior puts mass: ``"nonnegative"``, every weight >= 0 and the task's > 0; ``"half"``, the task's > 0.
PRIOR_SUPPORT = {
    "nonnegative": lambda v: np.all(v >= 0, axis=1) & (v[:, 0] > 0),
    "half": lambda v: v[:, 0] > 0,
}


def sample_prior(prior: str, size: int, dim: int, rng: np.random.Generator) -> np.ndarray:
    """``size`` unit vectors uniform on the part of the sphere that ``prior`` allows."""
    draws = normalise(rng.standard_normal((size, dim)))
    if prior == "nonnegative":
        return np.abs(draws)
    draws[:, 0] = np.abs(draws[:, 0])
    return draws


@lru_cache(maxsize=16)
def prior_mean(prior: str, dim: int) -> tuple[float, ...]:
    """The prior's mean of v (not normalised; a fixed Monte-Carlo estimate): its length r_0 is the prior's spread."""
    return tuple(sample_prior(prior, _PRIOR_DRAWS, dim, np.random.default_rng(0)).mean(axis=0))


class Block(NamedTuple):
    """Scaled choices that share a kind and an alternatives shape, with a weight per choice."""

    kind: int
    chosen: np.ndarray
    alternatives: np.ndarray
    weights: np.ndarray


def sample_posterior(
    blocks: Sequence[Block],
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
    allowed = PRIOR_SUPPORT[prior]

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
        proposal = normalise(chains + step * rng.standard_normal(chains.shape))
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
