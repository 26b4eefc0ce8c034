"""Two runs evaluated on the same starts, compared episode by episode.

``python benchmarks/paired_difference.py A/eval-....json B/eval-....json`` reads two ``sb3-humanaware eval``
records made with the same env, setting, evaluation seed, episode count and protocol (so episode i of each
starts from the same seed), and prints, per metric, the mean of B − A with its 95 % Student-t interval over
the episode pairs, the pairs' correlation (near 0: pairing the starts does not tighten the interval) and the shares of
episodes on which B is higher and lower (the rest are ties). Success (0/1 per episode) is left out: compare
its rates instead.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from sb3_humanaware.experiments.evaluation import COLUMNS, RATES, markdown_table, mean_ci


def pairing_key(record: dict[str, Any]) -> dict[str, Any]:
    """The fields of an evaluation record that must agree for episode i of two records to share its start."""
    return {"env": record["run"]["env"], "setting": record["run"]["setting"], "seed": record["seed"],
            "protocol": record["protocol"]}


def paired_rows(first: dict[str, Any], second: dict[str, Any]) -> list[list[str]]:
    """One table row per metric of ``second`` − ``first``; refuses records whose starts differ."""
    key_a, key_b = pairing_key(first), pairing_key(second)
    differing = [name for name in key_a if key_a[name] != key_b[name]]
    if differing:
        raise ValueError(f"the evaluations are not paired: they differ in {differing} "
                         f"({[key_a[name] for name in differing]} against {[key_b[name] for name in differing]}); "
                         "evaluate both with the same --seed, --episodes and person")
    rows = []
    for column, title in COLUMNS:
        if column in RATES:
            continue
        a = np.array([episode[column] for episode in first["episodes"]])
        b = np.array([episode[column] for episode in second["episodes"]])
        mean, half = mean_ci(b - a)
        both_vary = a.std() > 0 and b.std() > 0
        correlation = f"{np.corrcoef(a, b)[0, 1]:.2f}" if both_vary else "–"
        rows.append([title, f"{mean:.2f} ± {half:.2f}", correlation, f"{np.mean(b > a):.2f} / {np.mean(b < a):.2f}"])
    return rows


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("first", type=Path, help="evaluation record A (eval-*.json)")
    parser.add_argument("second", type=Path, help="evaluation record B, compared as B − A")
    args = parser.parse_args(argv)
    first, second = (json.loads(path.read_text()) for path in (args.first, args.second))
    rows = paired_rows(first, second)
    a, b = first["run"], second["run"]
    print(f"B − A over {len(first['episodes'])} paired episodes; A = {a['algo']} seed {a['seed']}, "
          f"B = {b['algo']} seed {b['seed']}")
    print(markdown_table(["metric", "mean B − A (95 %)", "correlation", "share B > A / B < A"], rows))


if __name__ == "__main__":
    main()
