"""The anticipation module: a motion predictor of the person's next joint angles, its data and its training.

The predictor reads the last k frames of ``[robot joints | human joints]`` (the history in the
robot's observation, :class:`~sb3_humanaware.common.layout.ObservationLayout`; the current frame last) and
predicts the person's joints at the next ``horizon`` steps. Two architectures:

- ``"mlp"`` (default): a 2 × 256 ReLU MLP on the whole normalised window. The windows are short
  (10 × 11 numbers) and the motion smooth, so a small MLP fits them as well as attention does; it
  trains in a few seconds per round on one CPU core, which keeps HumanAwarePPO near PPO's wall time.
- ``"transformer"``: an encoder over one token per person and frame (a person embedding and a learned
  position embedding added), read out from the person's tokens. ``predictor_kwargs`` select the
  paper's sizes: ``d_model=256, n_heads=8, d_ff=1024, n_layers=3`` (the authors' code; the defaults are
  smaller: 64, 4, 128, 2).

Both predict per-step displacements of the person's joints from the last observed frame, cumulated
over the horizon (as the paper's model does), on inputs and targets normalised with statistics fitted
at each training round and stored with the weights. The robot's joint angles come wrapped to [-π, π);
the predictor unwraps them along time first (around the current frame), so a crossing of ±π is not a
2π jump.

Training data (:func:`make_windows`) are cut from the rollout buffer's observations: the window of
step t is the history stored at t, its labels are the person's joints stored at t+1 … t+horizon of
the same episode. Labels never reach PPO: they are read from later observations in the buffer.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch as th
from torch import nn

from sb3_humanaware.common.layout import ObservationLayout
from sb3_humanaware.humanaware_ppo.settings import ARCHITECTURES, HORIZON, AnticipationSettings

#: The paper's dynamic foresight: (last episode step of the phase, frames ahead).
DYNAMIC_FORESIGHT = ((49, 10), (100, 8), (math.inf, 5))


def foresight_rows(steps: th.Tensor, foresight: str | int, horizon: int = HORIZON) -> th.Tensor:
    """Which predicted frame (0-based row; row r is r+1 steps ahead) the policy sees at each episode step.

    :param steps: episode steps t (integer tensor).
    :param foresight: ``"dynamic"`` (t < 50: 10 ahead, 50 ≤ t ≤ 100: 8, t > 100: 5, as the paper) or a
        fixed number of frames ahead in 1 … ``horizon``.
    :param horizon: frames the predictor outputs.
    """
    if foresight == "dynamic":
        ahead = th.full_like(steps, DYNAMIC_FORESIGHT[-1][1])
        for last_step, frames in reversed(DYNAMIC_FORESIGHT[:-1]):
            ahead = th.where(steps <= last_step, th.full_like(steps, frames), ahead)
        return ahead.clamp(max=horizon) - 1
    return th.full_like(steps, int(foresight) - 1)


def unwrap_angles(frames: th.Tensor) -> th.Tensor:
    """Unwrap angles along the time axis (dim -2) around the last frame: each frame becomes the last frame
    plus its difference to it, taken in [-π, π). Exact while a window stays within π of its last frame
    (10 frames at ≤ 0.25 rad per step move ≤ 2.5 rad); the last frame keeps its wrapped value."""
    last = frames[..., -1:, :]
    return last + _wrap(frames - last)


def _wrap(angles: th.Tensor) -> th.Tensor:
    return th.remainder(angles + math.pi, 2 * math.pi) - math.pi


class MotionPredictor(nn.Module):
    """Predicts the person's joints for the next ``horizon`` steps from a window of joint frames.

    :param n_robot_joints: robot joints per frame (first in the frame, wrapped angles).
    :param n_human_joints: human joints per frame.
    :param history_length: frames per window.
    :param horizon: future frames predicted.
    :param architecture: ``"mlp"`` or ``"transformer"``.
    :param hidden: MLP width.
    :param d_model: transformer width; ``n_heads``, ``d_ff``, ``n_layers`` as in ``nn.TransformerEncoderLayer``.
    """

    def __init__(
        self,
        n_robot_joints: int,
        n_human_joints: int,
        history_length: int,
        horizon: int = HORIZON,
        architecture: str = "mlp",
        hidden: int = 256,
        d_model: int = 64,
        n_heads: int = 4,
        d_ff: int = 128,
        n_layers: int = 2,
    ) -> None:
        super().__init__()
        if architecture not in ARCHITECTURES:
            raise ValueError(f"unknown predictor architecture {architecture!r}; valid: {list(ARCHITECTURES)}")
        if history_length < 2:
            raise ValueError(f"the predictor needs a history of at least 2 frames, got {history_length}")
        self.n_robot_joints, self.n_human_joints = n_robot_joints, n_human_joints
        self.history_length, self.horizon, self.architecture = history_length, horizon, architecture
        frame = n_robot_joints + n_human_joints
        self.register_buffer("input_mean", th.zeros(frame))
        self.register_buffer("input_std", th.ones(frame))
        self.register_buffer("output_std", th.ones(horizon, n_human_joints))
        outputs = horizon * n_human_joints
        if architecture == "mlp":
            self.net = nn.Sequential(
                nn.Linear(history_length * frame * 2, hidden), nn.ReLU(),
                nn.Linear(hidden, hidden), nn.ReLU(),
                nn.Linear(hidden, outputs),
            )
        else:
            self.robot_in = nn.Linear(2 * n_robot_joints, d_model)
            self.human_in = nn.Linear(2 * n_human_joints, d_model)
            self.person = nn.Parameter(th.zeros(2, d_model))
            self.position = nn.Parameter(th.randn(history_length, d_model) * 0.02)
            layer = nn.TransformerEncoderLayer(d_model, n_heads, d_ff, dropout=0.0, batch_first=True)
            self.encoder = nn.TransformerEncoder(layer, n_layers, enable_nested_tensor=False)
            self.head = nn.Linear(history_length * d_model, outputs)

    def _inputs(self, frames: th.Tensor) -> th.Tensor:
        """Per frame: normalised absolute joints (robot joints unwrapped) and normalised change from the last frame."""
        r = self.n_robot_joints
        last = frames[..., -1:, :]
        change = frames - last
        change = th.cat([_wrap(change[..., :r]), change[..., r:]], dim=-1)
        return th.cat([(last + change - self.input_mean) / self.input_std, change / self.input_std], dim=-1)

    def forward(self, frames: th.Tensor) -> th.Tensor:
        """:param frames: ``(batch, history_length, frame)``, oldest first.
        :return: the person's predicted joints, ``(batch, horizon, n_human_joints)``."""
        x = self._inputs(frames)
        batch = x.shape[0]
        if self.architecture == "mlp":
            steps = self.net(x.reshape(batch, -1))
        else:
            r, h = self.n_robot_joints, self.n_human_joints
            frame = r + h
            robot = th.cat([x[..., :r], x[..., frame:frame + r]], dim=-1)
            human = th.cat([x[..., r:frame], x[..., frame + r:]], dim=-1)
            tokens = th.cat([self.robot_in(robot) + self.person[0], self.human_in(human) + self.person[1]], dim=1)
            tokens = tokens + self.position.repeat(2, 1)
            encoded = self.encoder(tokens)[:, self.history_length:]  # the person's tokens
            steps = self.head(encoded.reshape(batch, -1))
        steps = steps.reshape(batch, self.horizon, self.n_human_joints) * self.output_std
        return frames[..., -1:, self.n_robot_joints:] + th.cumsum(steps, dim=1)

    def fit_normalisation(self, frames: th.Tensor, targets: th.Tensor) -> None:
        """Set the input and output statistics from training windows (see :func:`make_windows`)."""
        robot = unwrap_angles(frames[..., : self.n_robot_joints])
        flat = th.cat([robot, frames[..., self.n_robot_joints:]], dim=-1).reshape(-1, frames.shape[-1])
        self.input_mean.copy_(flat.mean(0))
        self.input_std.copy_(flat.std(0).clamp_min(1e-3))
        last = frames[:, -1:, self.n_robot_joints:]
        steps = th.diff(th.cat([last, targets], dim=1), dim=1)
        self.output_std.copy_(steps.std(0).clamp_min(1e-4))


def make_predictor(layout: ObservationLayout, architecture: str = "mlp", **kwargs: Any) -> MotionPredictor:
    """A predictor sized for an observation layout (``kwargs``: the :class:`MotionPredictor` options)."""
    return MotionPredictor(layout.n_robot_joints, layout.n_human_joints, layout.history_length,
                           architecture=architecture, **kwargs)


def episode_steps_of(observations: np.ndarray, layout: ObservationLayout, episode_steps: int) -> np.ndarray:
    """The integer episode step stored in each observation's step entry."""
    return np.rint(observations[..., layout.step][..., 0] * episode_steps).astype(np.int64)


def make_windows(
    observations: np.ndarray,
    layout: ObservationLayout,
    episode_steps: int,
    horizon: int = HORIZON,
    stride: int = 2,
    episodes: bool = False,
) -> tuple[np.ndarray, ...]:
    """Cut predictor windows from a rollout's observations.

    :param observations: ``(n_steps, n_envs, obs_size)``, in time order per env (a rollout buffer's array).
    :param layout: the observations' layout (must have a history).
    :param episode_steps: T, to read the step entry.
    :param horizon: future frames per label.
    :param stride: take every ``stride``-th step as a window start.
    :param episodes: also return each window's episode, an integer unique within this rollout.
    :return: windows ``(N, history_length, frame)`` and labels ``(N, horizon, n_human_joints)``: the person's
        joints at t+1 … t+horizon (and with ``episodes`` the ``(N,)`` episode ids). A window is kept only if
        those steps belong to the same episode.
    """
    steps = episode_steps_of(observations, layout, episode_steps)
    frames = layout.history_frames(observations)  # (n_steps, n_envs, k, frame)
    current_human = frames[:, :, -1, layout.frame_human]
    n = observations.shape[0] - horizon
    if n <= 0:
        empty = np.zeros((0, layout.history_length, layout.frame_size), np.float32)
        result = (empty, np.zeros((0, horizon, layout.n_human_joints), np.float32))
        return (*result, np.zeros(0, np.int64)) if episodes else result
    starts = np.arange(0, n, stride)
    ahead = starts[:, None] + np.arange(1, horizon + 1)  # (S, horizon)
    same_episode = np.all(steps[ahead] == steps[starts][:, None, :] + np.arange(1, horizon + 1)[:, None], axis=1)
    t, env = np.nonzero(same_episode)  # indices into starts, envs
    windows = frames[starts[t], env]
    labels = current_human[ahead[t], env[:, None]]
    result = (windows.astype(np.float32), labels.astype(np.float32))
    if not episodes:
        return result
    new_episode = np.ones_like(steps, dtype=bool)
    new_episode[1:] = steps[1:] != steps[:-1] + 1  # an episode starts wherever the step entry does not go on by one
    episode_of = np.cumsum(new_episode, axis=0) + np.arange(steps.shape[1]) * (len(steps) + 1)
    return (*result, episode_of[starts[t], env])


def constant_velocity(windows: th.Tensor, n_robot_joints: int, horizon: int = HORIZON) -> th.Tensor:
    """The baseline prediction: the person keeps the last step's joint velocity."""
    human = windows[..., n_robot_joints:]
    velocity = human[:, -1] - human[:, -2]
    return human[:, -1:] + velocity[:, None] * th.arange(1, horizon + 1, dtype=windows.dtype)[None, :, None]


def hold_last_frame(windows: th.Tensor, n_robot_joints: int, horizon: int = HORIZON) -> th.Tensor:
    """The simplest baseline: the person stays where it is (the last frame, repeated)."""
    return windows[:, -1:, n_robot_joints:].expand(-1, horizon, -1)


@dataclass(frozen=True)
class FitReport:
    """One training round: the last epoch's training loss and held-out mean squared errors (rad²)."""

    train_loss: float
    val_mse: float
    val_mse_constant_velocity: float
    val_mse_hold_last_frame: float
    val_mse_by_horizon: dict[int, float]
    n_train: int
    n_val: int


def fit_predictor(
    predictor: MotionPredictor,
    optimizer: th.optim.Optimizer,
    windows: np.ndarray,
    labels: np.ndarray,
    epochs: int = 20,
    batch_size: int = 256,
    val_fraction: float = 0.1,
    generator: th.Generator | None = None,
    episodes: np.ndarray | None = None,
) -> FitReport:
    """Train on the windows, ``val_fraction`` of them held out (untouched), and score the held-out part.

    With ``episodes`` (one id per window) whole episodes are held out, drawn at random until they hold
    ``val_fraction`` of the windows, so no held-out window shares frames with a training window; without, the
    latest ``val_fraction`` of the windows. The loss is the mean squared error of the per-step displacements in
    normalised units, on the person's joints only. The held-out score is in radians², with the constant-velocity
    and hold-last-frame baselines beside it.
    """
    x, y = th.as_tensor(windows), th.as_tensor(labels)
    n_val = max(int(len(x) * val_fraction), 1)
    if episodes is not None and len(np.unique(episodes)) > 1:
        ids = np.unique(episodes)
        order = ids[th.randperm(len(ids), generator=generator).numpy()]
        counts = np.array([np.count_nonzero(episodes == i) for i in order])
        held = order[: max(int(np.searchsorted(np.cumsum(counts), n_val)) + 1, 1)]
        if len(held) == len(ids):
            held = held[:-1]
        is_val = th.as_tensor(np.isin(episodes, held))
    else:
        is_val = th.arange(len(x)) >= len(x) - n_val
    n_train, n_val = int((~is_val).sum()), int(is_val.sum())
    if n_train < 1:
        raise ValueError(f"need at least 2 windows to fit the predictor, got {len(x)}")
    x_train, y_train, x_val, y_val = x[~is_val], y[~is_val], x[is_val], y[is_val]
    predictor.fit_normalisation(x_train, y_train)
    predictor.train()
    loss = th.tensor(0.0)
    for _ in range(epochs):
        order = th.randperm(n_train, generator=generator)
        for start in range(0, n_train, batch_size):
            index = order[start:start + batch_size]
            batch_x, batch_y = x_train[index], y_train[index]
            with th.enable_grad():
                predicted = predictor(batch_x)
                last = batch_x[:, -1:, predictor.n_robot_joints:]
                error = (th.diff(th.cat([last, predicted], 1), dim=1) - th.diff(th.cat([last, batch_y], 1), dim=1))
                loss = ((error / predictor.output_std) ** 2).mean()
                optimizer.zero_grad()
                loss.backward()
                optimizer.step()
    predictor.eval()
    with th.no_grad():
        squared = ((predictor(x_val) - y_val) ** 2).mean(dim=(0, 2))
        baseline = ((constant_velocity(x_val, predictor.n_robot_joints, predictor.horizon) - y_val) ** 2).mean()
        hold = ((hold_last_frame(x_val, predictor.n_robot_joints, predictor.horizon) - y_val) ** 2).mean()
    by_horizon = {h: float(squared[h - 1]) for h in (5, 8, 10) if h <= predictor.horizon}
    return FitReport(float(loss.detach()), float(squared.mean()), float(baseline), float(hold), by_horizon, n_train, n_val)


class PredictorTraining:
    """The predictor's data and its fitting schedule: windows of the latest rollouts, a fit when one is due.

    :meth:`add_rollout` cuts windows (:func:`make_windows`, stride 2) from a rollout's observations and keeps
    those of the last ``settings.interval`` rollouts; :meth:`due` is true after the first rollout and then every
    ``settings.interval`` rollouts; :meth:`fit` trains on the latest ``settings.windows`` of them, holding out
    whole episodes. HumanAwarePPO calls these after PPO's update, so the observations PPO trained on were
    featurised by the predictor that acted on them.
    """

    def __init__(self, predictor: MotionPredictor, optimizer: th.optim.Optimizer, settings: AnticipationSettings,
                 layout: ObservationLayout, episode_steps: int, seed: int | None) -> None:
        self.predictor, self.optimizer, self.settings = predictor, optimizer, settings
        self.layout, self.episode_steps = layout, episode_steps
        self.windows: deque[tuple[np.ndarray, np.ndarray, np.ndarray]] = deque(maxlen=settings.interval)
        self.generator = th.Generator().manual_seed(int(seed or 0))

    def add_rollout(self, observations: np.ndarray, rollout: int) -> None:
        """Cut and keep the windows of rollout number ``rollout`` (1 for the first); observations ``(n_steps, n_envs, obs)``."""
        windows, labels, episodes = make_windows(observations, self.layout, self.episode_steps, stride=2, episodes=True)
        offset = rollout * (observations.shape[0] + 1) * observations.shape[1]  # episode ids unique per rollout
        self.windows.append((windows, labels, episodes + offset))

    def due(self, rollout: int) -> bool:
        """Whether the predictor is fitted after rollout number ``rollout``."""
        return (rollout - 1) % self.settings.interval == 0

    def fit(self) -> FitReport | None:
        """Fit on the kept windows (None: fewer than two windows)."""
        windows, labels, episodes = (np.concatenate(parts)[-self.settings.windows:] for parts in zip(*self.windows))
        if len(windows) < 2:
            return None
        return fit_predictor(self.predictor, self.optimizer, windows, labels, epochs=self.settings.epochs,
                             batch_size=self.settings.batch_size, generator=self.generator, episodes=episodes)
