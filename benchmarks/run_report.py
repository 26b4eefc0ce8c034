"""One row per run: its training episodes' recent means beside its evaluation, every penalty, and its wall time.

``python benchmarks/run_report.py RUN_FOLDER ...`` (``sb3-humanaware run`` / ``train`` + ``eval`` folders) prints
two markdown tables. Training: the means over the last 100 training episodes (``episodes.csv``), the steps
trained and the training's wall time, summed over the run's starts (each start from its first to its last
TensorBoard event; a start interrupted after its last checkpoint counts the training it lost). Evaluation:
the run's own ``eval.json`` (mean ± 95 % interval over its episodes; success with Wilson's interval).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from sb3_humanaware.experiments.evaluation import COLUMNS, format_cell, markdown_table
from sb3_humanaware.experiments.results import training_wall_hours
from sb3_humanaware.experiments.runs import read_spec, recent_training, trained_steps


def label(folder: Path) -> str:
    spec = read_spec(folder)
    return f"{spec.label}, {spec.env.removeprefix('humanaware/')}, {spec.setting}, seed {spec.seed}"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", nargs="+", type=Path, help="run folders (each with a run.json)")
    parser.add_argument("--last", type=int, default=100, help="training episodes to average (default 100)")
    args = parser.parse_args(argv)
    names = [name for _, name in COLUMNS]
    training_rows, evaluation_rows = [], []
    for folder in args.runs:
        training = recent_training(folder, args.last)
        cells = [f"{training[key]:.2f}" if key in training else "–" for key, _ in COLUMNS]
        training_rows.append([label(folder), str(trained_steps(folder)), f"{training_wall_hours(folder):.2f}",
                              str(int(training["episodes"])), *cells])
        evaluation = folder / "eval.json"
        if evaluation.is_file():
            summary = json.loads(evaluation.read_text())["summary"]
            evaluation_rows.append([label(folder), *(format_cell(*summary[key]) if key in summary else "–"
                                                      for key, _ in COLUMNS)])
    print(f"Training: means over the last {args.last} training episodes\n")
    print(markdown_table(["run", "steps", "wall h", "episodes", *names], training_rows))
    if evaluation_rows:
        print("\nEvaluation (eval.json): mean ± 95 % interval\n")
        print(markdown_table(["run", *names], evaluation_rows))


if __name__ == "__main__":
    sys.exit(main())
