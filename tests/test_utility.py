"""The utility module: the contrastive likelihood, the sphere sampler, merging, persistence, validation."""
from __future__ import annotations

import numpy as np
import pytest
from humanaware_envs.preferences import PREFERENCE_SETTINGS

from sb3_humanaware import PreferencePosterior
from sb3_humanaware.utility import log_likelihood, merge_samples, synthetic_demonstrations

# per-episode scales: the task return (nearly the same in every candidate, so the choice turns on the
# preferences), then speed sums, Newtons, counts of the order the envs give
SCALES = np.array([1.0, 20.0, 5.0, 10.0, 2.0, 1.0])
BETA = 5.0


def _posterior_after(weights, seed: int = 0, **kwargs) -> PreferencePosterior:
    rng = np.random.default_rng(seed)
    demonstrations, alternatives = synthetic_demonstrations(np.asarray(weights), SCALES, 200, 500, BETA, rng)
    posterior = PreferencePosterior(5, rationality=BETA, merge_ratio=0.0, seed=seed, **kwargs)
    assert posterior.update(demonstrations, alternatives) is not None
    return posterior


@pytest.mark.parametrize("setting", sorted(PREFERENCE_SETTINGS))
def test_posterior_mean_recovers_each_named_settings_direction(setting):
    weights = np.asarray(PREFERENCE_SETTINGS[setting])
    estimate = _posterior_after(weights).raw_direction()
    assert estimate @ weights / np.linalg.norm(weights) >= 0.9


def _paired(weights, n_demonstrations: int, n_candidates: int, rng: np.random.Generator):
    """Each demonstration chosen from its own candidates; its alternatives are the ones it was not chosen over."""
    demonstrations, alternatives = [], []
    for _ in range(n_demonstrations):
        chosen, candidates = synthetic_demonstrations(np.asarray(weights), SCALES, 1, n_candidates, BETA, rng)
        keep = np.flatnonzero(~np.all(candidates == chosen[0], axis=1))[: n_candidates - 1]
        demonstrations.append(chosen[0])
        alternatives.append(candidates[keep])
    return np.array(demonstrations), np.array(alternatives)


@pytest.mark.parametrize("setting", sorted(PREFERENCE_SETTINGS))
def test_paired_alternatives_recover_each_named_settings_direction(setting):
    weights = np.asarray(PREFERENCE_SETTINGS[setting])
    demonstrations, alternatives = _paired(weights, 200, 8, np.random.default_rng(1))
    posterior = PreferencePosterior(5, rationality=BETA, merge_ratio=0.0, seed=0)
    report = posterior.update(demonstrations, alternatives)
    assert report is not None and report.n_alternatives == 200 * 7
    assert posterior.raw_direction() @ weights / np.linalg.norm(weights) >= 0.9


def test_paired_likelihood_contrasts_each_demonstration_with_its_own_alternatives_only():
    demonstrations = np.array([[1.0, 0.0], [0.0, 1.0]])
    own = np.array([[[0.0, 0.0]], [[0.0, 0.0]]])
    swapped = np.array([[[0.0, 1.0]], [[1.0, 0.0]]])  # each demonstration's alternative is the other one
    directions = np.array([[1.0, 0.0], [0.0, 1.0]])
    # along [1, 0]: the first beats its alternative by 1, the second ties with its own
    assert np.allclose(log_likelihood(directions, demonstrations, own, 1.0), np.log(1 / (1 + np.exp(-1.0))) + np.log(0.5))
    assert np.allclose(log_likelihood(directions, demonstrations, swapped, 1.0), log_likelihood(directions[::-1], demonstrations, swapped, 1.0))
    with pytest.raises(ValueError, match="paired alternatives"):
        PreferencePosterior(1).update(demonstrations, own[:1])


def test_estimate_is_in_task_reward_units_and_the_archive_mode_waits_for_a_second_batch():
    weights = np.asarray(PREFERENCE_SETTINGS["setting2"])
    posterior = _posterior_after(weights)
    estimate = posterior.reward_weights(1.0)
    assert np.argmax(estimate) == np.argmax(weights)
    assert 0.2 < np.linalg.norm(estimate) / np.linalg.norm(weights) < 5.0  # the scale is identified, roughly
    archive = PreferencePosterior(5, seed=0)
    demonstrations, alternatives = synthetic_demonstrations(weights, SCALES, 50, 300, 3.0, np.random.default_rng(0))
    assert archive.update(alternatives) is None and archive.update(demonstrations) is not None


def test_likelihood_prefers_the_direction_the_demonstrations_do_better_on():
    alternatives = -np.abs(np.random.default_rng(0).normal(size=(50, 2)))
    demonstrations = alternatives[np.argsort(alternatives[:, 0])[-10:]]  # best on feature 0
    directions = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]])
    scores = log_likelihood(directions, demonstrations, alternatives, 2.0)
    assert scores[0] > scores[1] and scores[0] > scores[2]


def test_samples_are_unit_vectors_and_a_resample_is_reproducible():
    first, second = _posterior_after(PREFERENCE_SETTINGS["setting1"]), _posterior_after(PREFERENCE_SETTINGS["setting1"])
    np.testing.assert_allclose(np.linalg.norm(first.samples, axis=1), 1.0)
    np.testing.assert_array_equal(first.samples, second.samples)
    assert first.samples.shape == (2000, 6)  # [task, five features]


@pytest.mark.parametrize("ratio", [0.0, 0.1, 0.3, 0.5, 1.0])
def test_merge_takes_the_documented_fraction_of_samples_from_the_previous_belief(ratio):
    previous, new = np.full((1000, 5), 1.0), np.full((1000, 5), 2.0)
    merged = merge_samples(previous, new, ratio, np.random.default_rng(0))
    assert len(merged) == 1000
    assert np.sum(merged[:, 0] == 1.0) == round(ratio * 1000)


def test_merging_pulls_the_estimate_towards_the_previous_belief():
    stay = _posterior_after(PREFERENCE_SETTINGS["setting2"])
    fresh = _posterior_after(PREFERENCE_SETTINGS["setting4"])
    before = stay.direction()
    stay.merge_ratio = 0.5
    stay.samples = merge_samples(stay.samples, fresh.samples, 0.5, stay.rng)
    merged = stay.direction()
    assert merged @ before > fresh.direction() @ before
    assert merged @ fresh.direction() > before @ fresh.direction()


def test_state_dict_round_trip_restores_samples_archive_scales_and_the_random_stream():
    posterior = _posterior_after(PREFERENCE_SETTINGS["setting0"])
    restored = PreferencePosterior(5, rationality=BETA, merge_ratio=0.0, seed=123)
    restored.load_state_dict(posterior.state_dict())
    np.testing.assert_array_equal(restored.samples, posterior.samples)
    np.testing.assert_array_equal(restored.scales, posterior.scales)
    batch, alternatives = synthetic_demonstrations(np.ones(5), SCALES, 50, 300, 3.0, np.random.default_rng(5))
    posterior.update(batch, alternatives)
    restored.update(batch, alternatives)
    np.testing.assert_array_equal(restored.samples, posterior.samples)
    with pytest.raises(KeyError, match="archive"):
        restored.load_state_dict({"samples": posterior.state_dict()["samples"]})


def test_a_feature_that_never_varies_gets_no_weight_until_it_does():
    posterior = PreferencePosterior(2, seed=0)
    rng = np.random.default_rng(0)
    batch = lambda last: np.column_stack([rng.normal(size=40), -rng.random(40), last])  # noqa: E731
    posterior.update(batch(np.zeros(40)), batch(np.zeros(40)))
    assert np.isnan(posterior.scales[2]) and posterior.reward_weights(10.0)[1] == 0.0
    posterior.update(batch(-rng.random(40)), batch(-rng.random(40)))
    assert np.isfinite(posterior.scales[2])


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"merge_ratio": 1.5}, "merge_ratio"), ({"rationality": 0.0}, "rationality"), ({"archive_size": 0}, "archive_size"),
])
def test_bad_settings_are_named(kwargs, message):
    with pytest.raises(ValueError, match=message):
        PreferencePosterior(5, **kwargs)


def test_bad_episode_features_are_rejected_before_touching_the_state():
    posterior = _posterior_after(PREFERENCE_SETTINGS["setting0"])
    samples = posterior.samples.copy()
    for bad in (np.zeros((4, 5)), np.zeros((0, 6)), np.full((4, 6), np.nan)):
        with pytest.raises(ValueError, match="episode features"):
            posterior.update(bad)
    np.testing.assert_array_equal(posterior.samples, samples)


def test_the_nonnegative_prior_never_rewards_a_penalty_and_the_half_prior_can():
    rng = np.random.default_rng(0)
    alternatives = np.column_stack([rng.normal(size=200), -rng.random((200, 2))])
    demonstrations = alternatives.copy()
    demonstrations[:, 1] -= 1.0  # the demonstrations are worse on feature 1
    weights = {}
    for prior in ("nonnegative", "half"):
        posterior = PreferencePosterior(2, rationality=3.0, prior=prior, seed=0)
        posterior.update(demonstrations, alternatives)
        assert np.all(posterior.samples[:, 0] > 0)
        weights[prior] = posterior.reward_weights(1.0)
    assert np.all(weights["nonnegative"] >= 0) and weights["half"][0] < 0
    with pytest.raises(ValueError, match="nonnegative"):
        PreferencePosterior(2, prior="positive")
