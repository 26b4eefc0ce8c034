"""Figures from runs' TensorBoard logs: learning curves and the preference estimate's trajectory (PNG, matplotlib)."""
from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from humanaware_envs.preferences import PREFERENCE_FEATURES, resolve_preference_weights  # noqa: E402
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator  # noqa: E402

from sb3_humanaware.files import atomic_path  # noqa: E402
from sb3_humanaware.runs import read_spec  # noqa: E402

CURVES = (("metrics/human_reward", "human reward"), ("metrics/success", "success rate"))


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


def learning_curves(runs: str | Path, out: str | Path, env: str | None = None, setting: str | None = None) -> Path:
    """Human reward and success rate vs steps, one line per method (mean over its runs), shaded ± 1 std."""
    groups: dict[str, list[Path]] = defaultdict(list)
    for path in sorted(Path(runs).glob("**/run.json")):
        spec = read_spec(path.parent)
        if (env is None or spec.env == env) and (setting is None or spec.setting == setting):
            groups[spec.label].append(path.parent)
    if not groups:
        raise ValueError(f"no runs under {runs} match env={env} setting={setting}")
    figure, axes = plt.subplots(1, len(CURVES), figsize=(6 * len(CURVES), 4))
    for axis, (tag, title) in zip(axes, CURVES):
        for label, folders in sorted(groups.items()):
            series = [s for s in (scalars(f, tag) for f in folders) if len(s[0])]
            if not series:
                continue
            grid = np.linspace(max(s[0][0] for s in series), min(s[0][-1] for s in series), 100)
            values = np.stack([np.interp(grid, s, v) for s, v in series])
            mean, std = values.mean(0), values.std(0)
            axis.plot(grid, mean, label=f"{label} ({len(series)})")
            axis.fill_between(grid, mean - std, mean + std, alpha=0.2)
        axis.set_xlabel("environment steps")
        axis.set_title(title)
        axis.legend()
    return _save(figure, out)


def weight_trajectory(folder: str | Path, out: str | Path) -> Path:
    """ŵ per feature (unit raw-feature weights) vs steps, the true direction dashed, and cos(ŵ, w_true)."""
    spec = read_spec(folder)
    true = resolve_preference_weights(spec.setting, None)
    true = true / np.linalg.norm(true)
    figure, (left, right) = plt.subplots(1, 2, figsize=(12, 4))
    found = False
    for i, name in enumerate(PREFERENCE_FEATURES):
        steps, values = scalars(folder, f"utility/w_{name}")
        if len(steps):
            found = True
            line, = left.plot(steps, values, label=name)
            left.axhline(true[i], color=line.get_color(), linestyle="--")
    if not found:
        raise ValueError(f"{folder} has no utility/w_* scalars (is it a HumanAwarePPO run with the utility module?)")
    left.set_title("ŵ (solid) and the true direction (dashed)")
    left.set_xlabel("environment steps")
    left.legend()
    steps, values = scalars(folder, "utility/cos_true")
    right.plot(steps, values)
    right.set_ylim(-1, 1)
    right.set_title("cos(ŵ, w_true)")
    right.set_xlabel("environment steps")
    return _save(figure, out)


def _save(figure: plt.Figure, out: str | Path) -> Path:
    """Save through a temporary file and rename, so a failed save leaves no half-written image."""
    figure.tight_layout()
    try:
        with atomic_path(out) as temporary:
            figure.savefig(temporary, dpi=100)
    finally:
        plt.close(figure)
    return Path(out)
