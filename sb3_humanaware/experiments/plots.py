"""Figures from runs' TensorBoard logs: learning curves and the preference estimate's trajectory (PNG, matplotlib)."""
from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import yaml  # noqa: E402
from humanaware_envs.preferences import PREFERENCE_FEATURES, resolve_preference_weights  # noqa: E402
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator  # noqa: E402

from sb3_humanaware.common.files import atomic_path  # noqa: E402
from sb3_humanaware.experiments.runs import read_spec, trained_steps, training_episodes  # noqa: E402
from sb3_humanaware.humanaware_ppo.settings import UtilitySettings  # noqa: E402

CURVES = (("human_reward", "human reward", None), ("success", "success rate", (-0.03, 1.03)))  # tag, title, y range
#: Learning curves average the training episodes that ended in this trailing window (the issue tracker's and
#: the docs' "last 100 training episodes").
WINDOW = 100
#: Series with at most this many points are drawn with markers (a single point is otherwise invisible).
MARKERS_UP_TO = 30


class NothingToPlot(ValueError):
    """A run that does not have the data of a figure (yet); the message says what is missing and why."""


def _marker(n_points: int) -> str | None:
    return "o" if n_points <= MARKERS_UP_TO else None


def scalars(folder: str | Path, tag: str) -> tuple[np.ndarray, np.ndarray]:
    """(steps, values) of a scalar over all TensorBoard event files of a run folder, in step order."""
    steps, values = [], []
    for events_dir in sorted({p.parent for p in Path(folder).glob("tb/**/events.out.tfevents.*")}):
        accumulator = EventAccumulator(str(events_dir), size_guidance={"scalars": 0}).Reload()
        if tag in accumulator.Tags()["scalars"]:
            for event in accumulator.Scalars(tag):
                steps.append(event.step)
                values.append(event.value)
    order = np.argsort(steps, kind="stable")
    return np.asarray(steps)[order], np.asarray(values)[order]


def training_curve(folder: str | Path, metric: str, window: int = WINDOW) -> tuple[np.ndarray, np.ndarray]:
    """(steps, values) of a metric's mean over the last ``window`` training episodes, at each episode's end.

    From the run's ``episodes.csv`` (every episode, resumed starts joined without the training they discarded)."""
    episodes = training_episodes(folder)
    steps = np.array([row["timesteps"] for row in episodes])
    values = np.array([row[metric] for row in episodes])
    sums = np.cumsum(np.concatenate([[0.0], values]))
    counts = np.minimum(np.arange(1, len(values) + 1), window)
    ends = np.arange(1, len(values) + 1)
    return steps, (sums[ends] - sums[ends - counts]) / counts


def learning_curves(runs: str | Path, out: str | Path, env: str | None = None, setting: str | None = None) -> Path:
    """Save :func:`learning_figure` of the runs as a PNG; return its path."""
    return _save(learning_figure(runs, env, setting), out)


def learning_figure(runs: str | Path, env: str | None = None, setting: str | None = None) -> plt.Figure:
    """Human reward and success rate of the training episodes (:func:`training_curve`) vs steps, one line per
    method (mean over its runs), shaded ± 1 std; the success rate on its whole range, [0, 1]."""
    groups: dict[str, list[Path]] = defaultdict(list)
    for path in sorted(Path(runs).glob("**/run.json")):
        spec = read_spec(path.parent)
        if (env is None or spec.env == env) and (setting is None or spec.setting == setting):
            groups[spec.label].append(path.parent)
    if not groups:
        raise ValueError(f"no runs under {runs} match env={env} setting={setting}")
    figure, axes = plt.subplots(1, len(CURVES), figsize=(6 * len(CURVES), 4))
    for axis, (tag, title, y_range) in zip(axes, CURVES):
        for label, folders in sorted(groups.items()):
            series = [s for s in (training_curve(f, tag) for f in folders) if len(s[0])]
            if not series:
                continue
            start, end = max(s[0] for s, _ in series), min(s[-1] for s, _ in series)
            grid = np.unique(np.concatenate([s for s, _ in series]))  # the runs' own steps, no invented points
            grid = grid[(grid >= start) & (grid <= end)]
            values = np.stack([np.interp(grid, s, v) for s, v in series])
            mean, std = values.mean(0), values.std(0)
            axis.plot(grid, mean, label=f"{label} ({len(series)})", marker=_marker(len(grid)))
            axis.fill_between(grid, mean - std, mean + std, alpha=0.2)
        if not axis.lines:
            axis.text(0.5, 0.5, "no finished training episode yet", ha="center", transform=axis.transAxes)
        axis.set_xlabel("environment steps")
        axis.set_title(f"{title} of the training episodes")
        axis.set_ylabel(f"mean of the last {WINDOW} episodes")
        if y_range:
            axis.set_ylim(*y_range)
        if axis.lines:
            axis.legend()
    return figure


def weight_trajectory(folder: str | Path, out: str | Path) -> Path:
    """Save :func:`weight_figure` of a run as a PNG; return its path."""
    return _save(weight_figure(folder), out)


def weight_figure(folder: str | Path) -> plt.Figure:
    """ŵ per feature (unit raw-feature weights) vs steps, the true direction dashed, and cos(ŵ, w_true) beside the
    prior mean's; readable from the first posterior update on. Raises :class:`NothingToPlot` before it."""
    spec = read_spec(folder)
    true = resolve_preference_weights(spec.setting, None)
    true = true / np.linalg.norm(true)
    series = [(i, name, *scalars(folder, f"utility/w_{name}")) for i, name in enumerate(PREFERENCE_FEATURES)]
    if not any(len(steps) for _, _, steps, _ in series):
        raise NothingToPlot(missing_estimate(Path(folder)))
    figure, (left, right) = plt.subplots(1, 2, figsize=(12, 4))
    for i, name, steps, values in series:
        if len(steps):
            line, = left.plot(steps, values, label=name, marker=_marker(len(steps)))
            left.axhline(true[i], color=line.get_color(), linestyle="--")
    left.set_title("ŵ (solid) and the true direction (dashed)")
    left.set_xlabel("environment steps")
    left.legend()
    for tag, label, style in (("utility/cos_true", "cos(ŵ, w_true)", "-"), ("utility/cos_true_prior_mean", "prior mean", ":")):
        steps, values = scalars(folder, tag)
        if len(steps):
            right.plot(steps, values, linestyle=style, marker=_marker(len(steps)), label=label)
    right.set_ylim(-1.05, 1.05)
    right.set_title("cosine with the true weights (1: the true direction)")
    right.set_xlabel("environment steps")
    right.legend()
    return figure


def missing_estimate(folder: Path) -> str:
    """Why a run has no preference estimate (yet), in words."""
    spec = read_spec(folder)
    if spec.algo != "humanaware_ppo":
        return f"{folder} is a {spec.algo} run: only HumanAwarePPO runs estimate the person's preference"
    entry = yaml.safe_load((folder / "config.yml").read_text())[spec.env]
    if not entry.get("utility", True):
        return f"{folder} was trained with utility=False: it has no preference estimate"
    interval = entry.get("utility_kwargs", {}).get("interval", UtilitySettings.interval)
    rollout = entry.get("n_steps", 4000) * entry.get("n_envs", 1)
    steps = trained_steps(folder)
    return (f"{folder} has no preference estimate yet: the posterior is first updated after utility_kwargs.interval="
            f"{interval} rollouts of {rollout} steps ({interval * rollout} steps), and this run has {steps}; "
            "train longer, or set --params utility_kwargs.interval:1")


def _save(figure: plt.Figure, out: str | Path) -> Path:
    """Save through a temporary file and rename, so a failed save leaves no half-written image."""
    figure.tight_layout()
    try:
        with atomic_path(out) as temporary:
            figure.savefig(temporary, dpi=100)
    finally:
        plt.close(figure)
    return Path(out)
