"""The utility module: the likelihood, the sampler, one posterior over all evidence, β inferred, queries, shaping."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest
from humanaware_envs.preferences import PREFERENCE_SETTINGS

from sb3_humanaware.common.oracle import PreferenceOracle
from sb3_humanaware.humanaware_ppo.settings import UtilitySettings
from sb3_humanaware.humanaware_ppo.utility.evidence import synthetic_demonstrations
from sb3_humanaware.humanaware_ppo.utility.posterior import PreferencePosterior
from sb3_humanaware.humanaware_ppo.utility.queries import ask_queries, query_information
from sb3_humanaware.humanaware_ppo.utility.sampler import log_likelihood, merge_samples

_SPEC = importlib.util.spec_from_file_location(
    "utility_synthetic", Path(__file__).resolve().parents[1] / "benchmarks" / "utility_synthetic.py")
synthetic = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(synthetic)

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
    assert np.allclose(log_likelihood(directions, demonstrations, own), np.log(1 / (1 + np.exp(-1.0))) + np.log(0.5))
    assert np.allclose(log_likelihood(directions, demonstrations, swapped), log_likelihood(directions[::-1], demonstrations, swapped))
    # the unnormalised θ = β·v: doubling it sharpens the choice; weights scale each choice's term
    assert log_likelihood(2 * directions, demonstrations, own)[0] > log_likelihood(directions, demonstrations, own)[0]
    assert np.allclose(log_likelihood(directions, demonstrations, own, np.array([2.0, 0.0]))[0],
                       2 * np.log(1 / (1 + np.exp(-1.0))))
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
    scores = log_likelihood(2.0 * directions, demonstrations, alternatives)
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
    with pytest.raises(ValueError, match="lacks .*evidence"):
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
    ({"rationality": "sharp"}, "'inferred' or a number"), ({"merge": "average"}, "power"), ({"evidence_size": 0}, "evidence_size"),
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


# ------------------------------------------------------------------ one posterior over all evidence


def _rounds(posterior: PreferencePosterior, weights, noise: float, rng, rounds: int = 10, per_round: int = 10) -> list[float]:
    """Rounds of outside-family choices (benchmarks/utility_synthetic.py); cos(ŵ, w) after each."""
    cosines = []
    for _ in range(rounds):
        chosen, alternatives = synthetic.outside_family_choices(np.asarray(weights), noise, per_round, rng)
        posterior.update(chosen, alternatives)
        cosines.append(synthetic.cosine(posterior.raw_direction(), np.asarray(weights)))
    return cosines


@pytest.mark.parametrize("weights", [PREFERENCE_SETTINGS["setting1"], np.array([0.5, 0.2, 1.0, 5.0, 30.0])])
def test_outside_family_choices_in_10_rounds_of_10_recover_the_direction_at_the_defaults(weights):
    cosines = _rounds(PreferencePosterior(5, seed=0), weights, synthetic.CHOOSERS["near-argmax"], np.random.default_rng(0))
    assert cosines[-1] >= 0.9


def test_evidence_accumulates_the_estimate_improves_with_data_and_beats_the_old_mixture():
    weights = PREFERENCE_SETTINGS["setting2"]
    pooled, mixed = [], []
    for seed in range(2):
        pooled.append(_rounds(PreferencePosterior(5, seed=seed), weights, 0.05, np.random.default_rng(seed), rounds=8))
        mixed.append(_rounds(PreferencePosterior(5, seed=seed, merge="mixture", merge_ratio=0.3, rationality=1.0),
                             weights, 0.05, np.random.default_rng(seed), rounds=8))
    pooled, mixed = np.mean(pooled, axis=0), np.mean(mixed, axis=0)
    assert pooled[-1] > pooled[0] + 0.1  # more data, a better estimate (in expectation over seeds)
    assert pooled[-1] > mixed[-1] + 0.1


def test_power_merge_weights_rounds_by_gamma_to_their_age_and_evidence_stays_bounded():
    weights = PREFERENCE_SETTINGS["setting1"]
    forgetful = PreferencePosterior(5, merge_ratio=0.5, evidence_size=25, seed=0)
    rng = np.random.default_rng(0)
    for _ in range(4):
        forgetful.update(*synthetic.outside_family_choices(np.asarray(weights), 0.05, 10, rng))
    assert sum(len(e) for e in forgetful.evidence) == 25
    assert [e.round for e in forgetful.evidence] == [1, 2, 3] and len(forgetful.evidence[0]) == 5
    blocks = forgetful._blocks()
    assert sorted(set(np.concatenate([b.weights for b in blocks]).round(4))) == [0.125, 0.25, 0.5]
    only_latest = PreferencePosterior(5, merge_ratio=0.0, seed=0)
    only_latest.update(*synthetic.outside_family_choices(np.asarray(weights), 0.05, 10, rng))
    only_latest.update(*synthetic.outside_family_choices(np.asarray(weights), 0.05, 10, rng))
    assert [e.round for e in only_latest.evidence] == [1]


def test_rationality_is_inferred_sharp_choosers_give_sharp_posteriors():
    weights = np.asarray(PREFERENCE_SETTINGS["setting2"])
    reports = {}
    for beta in (0.3, 30.0):
        demonstrations, alternatives = synthetic_demonstrations(weights, SCALES, 100, 300, beta, np.random.default_rng(0))
        posterior = PreferencePosterior(5, seed=0)
        reports[beta] = posterior.update(demonstrations, alternatives)
    assert reports[30.0].rationality["demonstration"] > 5 * reports[0.3].rationality["demonstration"]
    assert reports[30.0].confidence > reports[0.3].confidence + 0.3


def test_the_shaping_term_is_zero_without_evidence_small_while_unsure_and_bounded_in_spread():
    posterior = PreferencePosterior(5, seed=0)
    assert posterior.confidence() == 0.0 and not np.any(posterior.shaping(1.0).weights)
    rng = np.random.default_rng(0)
    noise = np.column_stack([rng.normal(size=40), -rng.random((40, 5))])
    posterior.update(noise, noise[rng.permutation(40)][:, None])  # choices that say nothing
    assert posterior.confidence() < 0.3
    sure = _posterior_after(PREFERENCE_SETTINGS["setting1"])
    assert sure.confidence() > 0.8
    bounded, free = sure.shaping(1.0, max_spread=0.5), sure.shaping(1.0, max_spread=None)
    assert free.raw_spread_ratio > 0.5 and bounded.spread_ratio == pytest.approx(0.5)
    np.testing.assert_allclose(bounded.weights, free.weights * 0.5 / free.raw_spread_ratio)
    np.testing.assert_allclose(free.weights, sure.confidence() * sure.reward_weights(1.0))


def test_state_dict_keeps_every_stored_choice_as_tensors():
    posterior = PreferencePosterior(5, seed=0)
    rng = np.random.default_rng(0)
    for _ in range(2):
        posterior.update(*synthetic.outside_family_choices(np.asarray(PREFERENCE_SETTINGS["setting1"]), 0.05, 10, rng))
    state = posterior.state_dict()
    assert all(hasattr(value, "numpy") for value in state.values())  # tensors only, no pickled objects
    restored = PreferencePosterior(5, seed=9)
    restored.load_state_dict(state)
    assert [(e.kind, e.round, e.chosen.shape) for e in restored.evidence] == \
        [(e.kind, e.round, e.chosen.shape) for e in posterior.evidence]
    posterior.resample()
    restored.resample()
    np.testing.assert_array_equal(posterior.samples, restored.samples)


def test_mixture_merge_is_kept_as_a_named_option():
    posterior = PreferencePosterior(5, merge="mixture", merge_ratio=0.3, rationality=1.0, seed=0)
    rng = np.random.default_rng(0)
    posterior.update(*synthetic.outside_family_choices(np.asarray(PREFERENCE_SETTINGS["setting1"]), 0.05, 10, rng))
    first = posterior.samples.copy()
    posterior.update(*synthetic.outside_family_choices(np.asarray(PREFERENCE_SETTINGS["setting1"]), 0.05, 10, rng))
    kept = (posterior.samples[:, None, :] == first[None]).all(axis=2).any(axis=1)
    assert kept.sum() == round(0.3 * len(first))  # γ·N rows come from the previous belief


# ------------------------------------------------------------------ queries (explicit feedback)


def test_the_oracle_answers_boltzmann_rationally_on_its_own_return():
    oracle = PreferenceOracle(np.array([1.0, 0.0]), rationality=0.5, seed=0)
    better, worse = np.array([1.0, -1.0, 0.0]), np.array([1.0, -3.0, 0.0])  # same task return, less cost
    share = np.mean([oracle.answer(better, worse) for _ in range(4000)])
    assert share == pytest.approx(1 / (1 + np.exp(-0.5 * 2.0)), abs=0.03)
    with pytest.raises(ValueError, match="rationality"):
        PreferenceOracle(np.ones(2), rationality=0.0)


def test_mutual_information_prefers_a_question_the_samples_disagree_on():
    posterior = _posterior_after(PREFERENCE_SETTINGS["setting2"])
    same = np.zeros(6)
    tiny = np.array([0.0, 0.0, 0.0, -1e-6, 0.0, 0.0])
    # along the feature the estimate is unsure about vs a difference that decides nothing
    spread = posterior.samples.std(axis=0)
    informative = np.zeros(6)
    informative[int(np.argmax(spread))] = -3 * posterior.scales[int(np.argmax(spread))]
    scores = query_information(posterior, np.stack([same, same]), np.stack([tiny, informative]))
    assert scores[1] > scores[0] >= 0


def test_active_queries_recover_the_direction_and_beat_random_pairs():
    weights = np.asarray(PREFERENCE_SETTINGS["setting2"])
    candidates = synthetic.candidate_episodes(30, np.random.default_rng(0))
    final = {}
    for selection in ("information", "random"):
        cosines = []
        for seed in range(1):
            posterior = PreferencePosterior(5, seed=seed)
            asked = ask_queries(posterior, candidates, PreferenceOracle(weights, 1.0, seed), 50, selection,
                                np.random.default_rng(seed))
            assert asked == 50 and sum(len(e) for e in posterior.evidence) == 50
            assert {e.kind for e in posterior.evidence} == {"answer"}
            posterior.update(None)
            cosines.append(synthetic.cosine(posterior.raw_direction(), weights))
        final[selection] = np.mean(cosines)
    assert final["information"] >= 0.85
    assert final["information"] > final["random"]


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"feedback": "asks"}, "feedback"), ({"feedback": "queries", "queries_per_update": -1}, "queries_per_update"),
    ({"feedback": "queries", "queries_per_update": 0}, "queries_per_update must be an integer >= 1"),
    ({"feedback": "both", "query_budget": 1.5}, "query_budget"), ({"query_rationality": 0.0}, "query_rationality"),
    ({"query_selection": "volume"}, "query_selection"), ({"interval": 0}, "interval"),
    ({"preference_scale": -1.0}, "preference_scale"), ({"query_candidates": 1}, "query_candidates"),
])
def test_bad_utility_settings_are_named(kwargs, message):
    with pytest.raises(ValueError, match=f"utility_kwargs: .*{message}"):
        UtilitySettings.from_kwargs(kwargs)
    UtilitySettings.from_kwargs({"feedback": "replay", "queries_per_update": 0, "query_budget": 0})  # none asked
    with pytest.raises(ValueError, match=r"unknown key\(s\) \['merge_rate'\]; allowed: \['interval', 'feedback'"):
        UtilitySettings.from_kwargs({"merge_rate": 0.5})
