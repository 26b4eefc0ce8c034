"""The anticipation module: foresight, windows, unwrapping, the predictor and the features extractor."""
from __future__ import annotations

import itertools

import numpy as np
import pytest
import torch as th
from fake_env import one_torch_thread  # noqa: F401
from gymnasium import spaces

from sb3_humanaware.common.layout import ObservationLayout
from sb3_humanaware.humanaware_ppo.anticipation import (
    MotionPredictor,
    constant_velocity,
    fit_predictor,
    foresight_rows,
    hold_last_frame,
    make_windows,
    unwrap_angles,
)
from sb3_humanaware.humanaware_ppo.policies import AnticipationExtractor
from sb3_humanaware.humanaware_ppo.settings import check_foresight

LAYOUT = ObservationLayout(robot_obs_size=25, n_robot_joints=7, n_human_joints=4, history_length=10)
T = 200


def test_dynamic_foresight_is_10_8_5_frames_ahead_at_the_papers_phase_boundaries():
    steps = th.tensor([0, 9, 49, 50, 100, 101, 199])
    ahead = foresight_rows(steps, "dynamic") + 1
    assert ahead.tolist() == [10, 10, 10, 8, 8, 5, 5]
    assert (foresight_rows(steps, 3) + 1).tolist() == [3] * 7


@pytest.mark.parametrize("bad", ["soon", -1, 11, 2.5, True])
def test_bad_foresight_names_the_allowed_values(bad):
    with pytest.raises(ValueError, match="dynamic"):
        check_foresight(bad)


def test_unwrap_turns_a_crossing_of_pi_into_a_smooth_motion():
    angles = np.linspace(2.9, 3.5, 10)
    wrapped = (angles + np.pi) % (2 * np.pi) - np.pi
    unwrapped = unwrap_angles(th.tensor(wrapped, dtype=th.float64)[None, :, None])[0, :, 0].numpy()
    np.testing.assert_allclose(unwrapped, angles - 2 * np.pi, atol=1e-9)  # smooth, around the last frame
    assert unwrapped[-1] == wrapped[-1]


def _rollout(n_steps: int, n_envs: int, episode_length: int, seed: int = 0) -> np.ndarray:
    """Observations laid out as HumanInTheLoop's, with a random walk of joints and episodes of a given length."""
    rng = np.random.default_rng(seed)
    observations = np.zeros((n_steps, n_envs, LAYOUT.size), np.float32)
    for env in range(n_envs):
        history = np.zeros((LAYOUT.history_length, LAYOUT.frame_size))
        frame = np.zeros(LAYOUT.frame_size)
        for t in range(n_steps):
            step = (t + 3 * env) % episode_length
            frame = rng.normal(size=LAYOUT.frame_size) if step == 0 else frame + rng.normal(0, 0.01, LAYOUT.frame_size)
            history = np.repeat(frame[None], LAYOUT.history_length, 0) if step == 0 else np.vstack([history[1:], frame])
            observations[t, env, LAYOUT.history] = history.ravel()
            observations[t, env, LAYOUT.step] = step / T
    return observations


def test_windows_hold_the_later_human_joints_of_the_same_episode_only():
    observations = _rollout(n_steps=120, n_envs=2, episode_length=40)
    windows, labels = make_windows(observations, LAYOUT, T, stride=1)
    frames = LAYOUT.history_frames(observations)
    steps = np.rint(observations[..., LAYOUT.step][..., 0] * T).astype(int)
    expected = []
    for env in range(2):
        for t in range(120 - 10):
            if all(steps[t + j, env] == steps[t, env] + j for j in range(1, 11)):
                expected.append((t, env))
    assert len(windows) == len(expected) > 0
    found = {(round(float(w[-1, 0]), 5), round(float(w[-1, 1]), 5)) for w in windows}
    for t, env in expected:
        assert (round(float(frames[t, env, -1, 0]), 5), round(float(frames[t, env, -1, 1]), 5)) in found
    # each label row is the current human frame of a later observation of the same episode
    index = {tuple(np.round(frames[t, e, -1], 5)): (t, e) for t in range(120) for e in range(2)}
    for window, label in zip(windows, labels):
        t, env = index[tuple(np.round(window[-1], 5))]
        np.testing.assert_allclose(label, frames[t + 1:t + 11, env, -1, LAYOUT.frame_human], atol=1e-6)
    assert len(make_windows(observations, LAYOUT, T, stride=2)[0]) < len(windows)


def test_windows_know_their_episode_and_the_held_out_windows_are_whole_episodes():
    observations = _rollout(n_steps=120, n_envs=2, episode_length=40)
    windows, labels, episodes = make_windows(observations, LAYOUT, T, stride=1, episodes=True)
    counts = np.bincount(np.unique(episodes, return_inverse=True)[1])
    assert sorted(counts.tolist()) == [27, 30, 30, 30, 30, 30]  # env 1 starts 3 steps into an episode
    predictor = MotionPredictor(7, 4, 10)
    report = fit_predictor(predictor, th.optim.Adam(predictor.parameters(), 1e-3), windows, labels, epochs=1,
                           generator=th.Generator().manual_seed(0), episodes=episodes, val_fraction=0.2)
    whole = {sum(subset) for k in range(1, 6) for subset in itertools.combinations(counts.tolist(), k)}
    assert report.n_val in whole and report.n_val >= 0.2 * len(windows)
    assert report.n_train + report.n_val == len(windows)


def test_the_predictor_learns_smooth_motion_better_than_constant_velocity():
    rng = np.random.default_rng(0)
    time = np.arange(30) * 0.1
    phases, speeds = rng.uniform(0, 2 * np.pi, (600, 11)), rng.uniform(0.5, 2.0, (600, 11))
    motion = np.sin(speeds[:, None, :] * time[None, :, None] + phases[:, None, :]).astype(np.float32)
    windows, labels = motion[:, :10], motion[:, 10:20, 7:]
    predictor = MotionPredictor(7, 4, 10)
    report = fit_predictor(predictor, th.optim.Adam(predictor.parameters(), 1e-3), windows, labels, epochs=40,
                           generator=th.Generator().manual_seed(0))
    assert report.val_mse < 0.5 * report.val_mse_constant_velocity
    assert report.val_mse < 0.5 * report.val_mse_hold_last_frame
    assert set(report.val_mse_by_horizon) == {5, 8, 10}


def test_transformer_predictor_with_the_papers_sizes_runs():
    predictor = MotionPredictor(7, 4, 10, architecture="transformer", d_model=256, n_heads=8, d_ff=1024, n_layers=3)
    out = predictor(th.zeros(3, 10, 11))
    assert out.shape == (3, 10, 4)
    with pytest.raises(ValueError, match="mlp"):
        MotionPredictor(7, 4, 10, architecture="gru")


def test_hold_last_frame_baseline_repeats_the_last_frame():
    windows = th.arange(10, dtype=th.float32)[None, :, None].repeat(1, 1, 11)
    np.testing.assert_allclose(hold_last_frame(windows, 7)[0].numpy(), np.full((10, 4), 9.0))


def test_constant_velocity_baseline_extrapolates_the_last_step():
    windows = th.zeros(1, 10, 11)
    windows[0, :, 7:] = th.arange(10, dtype=th.float32)[:, None]
    np.testing.assert_allclose(constant_velocity(windows, 7)[0, :, 0].numpy(), np.arange(10, 20))


def _extractor(**kwargs) -> AnticipationExtractor:
    space = spaces.Box(-np.inf, np.inf, (LAYOUT.size,), np.float32)
    return AnticipationExtractor(space, 25, 7, 4, 10, T, **kwargs)


def test_extractor_appends_the_predicted_frame_chosen_by_the_foresight():
    extractor = _extractor()
    predictor = MotionPredictor(7, 4, 10)
    extractor.attach_predictor(predictor)
    observations = th.as_tensor(_rollout(1, 3, 200).reshape(3, -1))
    observations[:, LAYOUT.step] = th.tensor([[10 / T], [60 / T], [150 / T]])
    features = extractor(observations)
    predicted = predictor(LAYOUT.history_frames(observations))
    assert features.shape == (3, 29)
    np.testing.assert_allclose(features[:, :25], observations[:, :25])
    for i, row in enumerate((9, 7, 4)):
        np.testing.assert_allclose(features[i, 25:].detach(), predicted[i, row].detach(), atol=1e-6)
    assert not any(p is q for p in extractor.parameters() for q in predictor.parameters())


def test_extractor_ablations_current_joints_and_no_anticipation():
    observations = th.as_tensor(_rollout(1, 2, 200).reshape(2, -1))
    current = _extractor(foresight=0)(observations)
    np.testing.assert_allclose(current[:, 25:], LAYOUT.history_frames(observations)[:, -1, 7:])
    assert _extractor(anticipation=False)(observations).shape == (2, 25)
    with pytest.raises(ValueError, match="size 136"):
        AnticipationExtractor(spaces.Box(-1, 1, (30,), np.float32), 25, 7, 4, 10, T)
