"""The paper's tables from evaluated runs (``eval.json`` in each run folder, see :mod:`sb3_humanaware.runs`).

Each cell is the mean and 95 % CI over runs (seeds, and settings where a table averages them) of each run's
mean over its evaluation episodes (Student-t; the success rate: a percentile bootstrap, inside [0, 1]). Where no run of a group ever completed the task (success rate 0),
the other cells read "/", as in the paper.

- Table 1: preference settings averaged, one block per env.
- Table 2: tasks (Feeding, Drinking, Bed Bathing; Sawyer), settings averaged.
- Table 3: robots (Feeding), settings averaged.
- Table 4: the ablation without the utility module (HumanAwarePPO runs grouped by ``utility``).
- Table 5: merge ratios (HumanAwarePPO runs grouped by ``merge_ratio``).
"""
from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path
from typing import Any, Callable

from sb3_humanaware.evaluation import COLUMNS, RATES, confidence_interval, format_cell, markdown_table

TABLE_COLUMNS = COLUMNS[:5]
TABLES = {1: "preference settings averaged", 2: "tasks", 3: "robots", 4: "ablation: without the utility module",
          5: "merge ratio"}
_DEFAULTS = {"utility": True, "merge_ratio": 0.3}


def collect(runs: str | Path) -> list[dict[str, Any]]:
    """Every evaluated run below ``runs``: its spec (``run``) and per-column means (``means``)."""
    records = []
    for path in sorted(Path(runs).glob("**/eval.json")):
        data = json.loads(path.read_text())
        records.append({"run": data["run"], "means": {key: value[0] for key, value in data["summary"].items()}})
    return records


def _label(run: dict[str, Any]) -> str:
    return run["name"] or run["algo"]


def _param(run: dict[str, Any], key: str) -> Any:
    return run["params"].get(key, _DEFAULTS[key])


def _block(title: str, records: list[dict[str, Any]], row_key: Callable[[dict[str, Any]], str]) -> str:
    groups: dict[str, list[dict[str, float]]] = defaultdict(list)
    for record in records:
        groups[row_key(record["run"])].append(record["means"])
    rows = []
    for name in sorted(groups):
        means = groups[name]
        never = all(m["success"] == 0 for m in means)
        cells = [format_cell(*confidence_interval((m[key] for m in means), rate=key in RATES)) if key == "success" or not never else "/"
                 for key, _ in TABLE_COLUMNS]
        rows.append([name, str(len(means)), *cells])
    return f"**{title}**\n\n" + markdown_table(["Method", "Runs", *(t for _, t in TABLE_COLUMNS)], rows)


def _task_of(env: str) -> str:
    return env.split("/")[-1].removesuffix("-v0")


def make_table(number: int, records: list[dict[str, Any]]) -> str:
    """One of the paper's tables (:data:`TABLES`) as Markdown."""
    if number not in TABLES:
        raise ValueError(f"unknown table {number}; valid: {sorted(TABLES)} ({TABLES})")
    if not records:
        raise ValueError("no evaluated runs found (run `sb3-humanaware eval` on the runs first)")
    heading = f"### Table {number}: {TABLES[number]}\n\n"
    by_env: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for record in records:
        by_env[record["run"]["env"]].append(record)
    if number == 1:
        blocks = [_block(env, rs, _label) for env, rs in sorted(by_env.items())]
    elif number in (2, 3):
        keep = (lambda e: e.endswith("Sawyer-v0")) if number == 2 else (lambda e: "/Feeding" in e)
        blocks = [_block(_task_of(env), rs, _label) for env, rs in sorted(by_env.items()) if keep(env)]
    else:
        key = "utility" if number == 4 else "merge_ratio"
        ours = [r for r in records if r["run"]["algo"] == "humanaware_ppo"]
        blocks = [_block(env, [r for r in ours if r["run"]["env"] == env], lambda run: f"{key}={_param(run, key)}")
                  for env in sorted({r["run"]["env"] for r in ours})]
    if not blocks:
        raise ValueError(f"no runs fit table {number} ({TABLES[number]})")
    return heading + "\n".join(blocks)
