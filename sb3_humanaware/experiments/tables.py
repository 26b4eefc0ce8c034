"""The paper's tables from evaluated runs (``eval.json`` in each run folder, see :mod:`sb3_humanaware.experiments.runs`).

- Table 1: preference settings averaged, one block per env.
- Table 2: tasks (Feeding, Drinking, Bed Bathing; Sawyer), settings averaged.
- Table 3: robots (Feeding), settings averaged.
- Table 4: the ablation without the utility module (HumanAwarePPO runs by ``utility``).
- Table 5: merge ratios (HumanAwarePPO runs by ``utility_kwargs.merge_ratio``).

How a cell is made, so that a table compares like with like:

- **One evaluation protocol per table.** Every run in a table was evaluated with the same person, number of
  episodes, action mode (sampled or deterministic) and episode ending (at success or at the time limit), and
  trained for the same budget; otherwise the table is refused, naming the protocols found. The heading
  states the protocol.
- **Settings averaged per setting first.** A run contributes its mean over its evaluation episodes. A row
  takes, per preference setting, the mean over its seeds, then the plain mean over settings. The ± is the
  95 % Student-t interval from the seed-to-seed spread alone (the variance pooled within settings: the
  settings are fixed conditions, not samples); with one seed per setting there is none ("n/a").
- **Complete rows.** A row should hold all five settings with the same seeds in each; a row that does not
  is marked ``!`` in its Settings or Seeds column (``strict=True``: refused).
- **Ablations differ in one parameter.** Tables 4 and 5 hold HumanAwarePPO runs grouped by the table's own
  parameter; a run that also changes another parameter from its config's value goes into a separate block
  named after that change, never into the default block's rows.
- Where no run of a row ever completed the task (success rate 0), the other cells read "/", as in the paper.
"""
from __future__ import annotations

import inspect
import json
import math
from collections import defaultdict
from functools import lru_cache
from pathlib import Path
from typing import Any, Callable

import numpy as np
from humanaware_envs.preferences import PREFERENCE_SETTINGS

from sb3_humanaware.experiments.evaluation import (
    COLUMNS,
    describe_protocol,
    markdown_table,
    t_quantile_95,
)

TABLE_COLUMNS = COLUMNS[:5]
TABLES = {1: "preference settings averaged", 2: "tasks", 3: "robots", 4: "ablation: without the utility module",
          5: "merge ratio"}
_ABLATION_KEYS = {4: "utility", 5: "utility_kwargs.merge_ratio"}
_INCOMPLETE = "!"

Record = dict[str, Any]


def collect(runs: str | Path) -> list[Record]:
    """Every evaluated run below ``runs``: its spec (``run``), per-column means (``means``) and ``protocol``."""
    records = []
    for path in sorted(Path(runs).glob("**/eval.json")):
        data = json.loads(path.read_text())
        if "protocol" not in data:
            raise ValueError(f"{path} records no evaluation protocol (sb3-humanaware 0.3.0 or earlier): evaluate the "
                             "run again with `sb3-humanaware eval <run> --replace`")
        records.append({"run": data["run"], "means": {key: value[0] for key, value in data["summary"].items()},
                        "protocol": data["protocol"]})
    return records


def _label(run: dict[str, Any]) -> str:
    return run["name"] or run["algo"]


@lru_cache(maxsize=None)
def _config_value(algo: str, env: str, config: str | None, key: str) -> Any:
    """The value a run of ``algo`` gets for ``key`` (``group.option`` for a grouped option) without overrides: its
    config's, else the default."""
    from sb3_humanaware.experiments.configs import ALGORITHMS, GROUPS, load_entry

    flat = _flat(load_entry(algo, env, config))
    if key in flat:
        return flat[key]
    group, dot, option = key.partition(".")
    if dot:
        return getattr(GROUPS[group](), option) if group in GROUPS else None
    parameter = inspect.signature(ALGORITHMS[algo].__init__).parameters.get(key)
    return None if parameter is None or parameter.default is inspect.Parameter.empty else parameter.default


def _flat(params: dict[str, Any]) -> dict[str, Any]:
    """Overrides with each grouped option as its own ``group.option`` key."""
    from sb3_humanaware.experiments.configs import GROUPS

    flat: dict[str, Any] = {}
    for key, value in params.items():
        if key in GROUPS and isinstance(value, dict):
            flat.update({f"{key}.{option}": inner for option, inner in value.items()})
        else:
            flat[key] = value
    return flat


def _value(run: dict[str, Any], key: str) -> Any:
    params = _flat(run["params"])
    if key in params:
        return params[key]
    return _config_value(run["algo"], run["env"], run.get("config"), key)


def _other_changes(run: dict[str, Any], key: str) -> str:
    """The run's overrides, other than ``key``, that differ from its config ("" for none)."""
    changed = {k: v for k, v in sorted(_flat(run["params"]).items())
               if k != key and v != _config_value(run["algo"], run["env"], run.get("config"), k)}
    return ", ".join(f"{k}={v}" for k, v in changed.items())


def _settings_mean(groups: dict[str, list[float]]) -> tuple[float, float]:
    """Mean over settings of the per-setting means; the 95 % half-width from the pooled seed variance (nan if none)."""
    means = [float(np.mean(values)) for values in groups.values()]
    mean = float(np.mean(means))
    dof = sum(len(values) - 1 for values in groups.values())
    if dof == 0:
        return mean, math.nan
    pooled = sum(float(((np.asarray(values) - np.mean(values)) ** 2).sum()) for values in groups.values()) / dof
    standard_error = math.sqrt(pooled * sum(1.0 / len(values) for values in groups.values())) / len(groups)
    return mean, t_quantile_95(dof) * standard_error


def _cell(mean: float, half_width: float) -> str:
    return f"{mean:.2f} ± {'n/a' if math.isnan(half_width) else f'{half_width:.2f}'}"


def _coverage(by_setting: dict[str, list[Record]]) -> tuple[str, str, list[str]]:
    """The Settings and Seeds cells of a row (its runs by setting), and what keeps it from being complete."""
    seeds = {setting: {r["run"]["seed"] for r in runs} for setting, runs in by_setting.items()}
    missing = [s for s in PREFERENCE_SETTINGS if s not in seeds]
    problems = [f"missing {', '.join(missing)}"] if missing else []
    settings = f"{len(seeds)}/{len(PREFERENCE_SETTINGS)}" + (_INCOMPLETE if missing else "")
    counts = sorted({len(s) for s in seeds.values()})
    if len({frozenset(s) for s in seeds.values()}) > 1:
        problems.append("different seeds in different settings")
        return settings, f"{counts[0]}-{counts[-1]}{_INCOMPLETE}" if len(counts) > 1 else f"{counts[0]}{_INCOMPLETE}", problems
    return settings, str(counts[0]), problems


def _block(title: str, records: list[Record], row_key: Callable[[dict[str, Any]], str], strict: bool) -> str:
    rows_of: dict[str, list[Record]] = defaultdict(list)
    for record in records:
        rows_of[row_key(record["run"])].append(record)
    rows, notes = [], []
    for name in sorted(rows_of):
        group = rows_of[name]
        by_setting: dict[str, list[Record]] = defaultdict(list)
        for record in group:
            by_setting[record["run"]["setting"]].append(record)
        settings, seeds, problems = _coverage(by_setting)
        if problems:
            if strict:
                raise ValueError(f"{title}, row {name!r} is incomplete: {'; '.join(problems)}")
            notes.append(f"{name}: {'; '.join(problems)}")
        never = all(r["means"]["success"] == 0 for r in group)
        cells = [_cell(*_settings_mean({s: [r["means"][key] for r in runs] for s, runs in by_setting.items()}))
                 if key == "success" or not never else "/" for key, _ in TABLE_COLUMNS]
        rows.append([name, settings, seeds, *cells])
    text = f"**{title}**\n\n" + markdown_table(["Method", "Settings", "Seeds", *(t for _, t in TABLE_COLUMNS)], rows)
    if notes:
        text += f"\n{_INCOMPLETE} not comparable with a full settings average: " + "; ".join(notes) + "\n"
    return text


def _protocol_line(records: list[Record]) -> str:
    """The one protocol of ``records`` as a sentence; a ValueError naming them if they differ."""
    found: dict[str, int] = defaultdict(int)
    for record in records:
        found[describe_protocol(record["protocol"], record["run"]["timesteps"])] += 1
    if len(found) > 1:
        listed = "; ".join(f"{protocol} ({n} runs)" for protocol, n in sorted(found.items()))
        raise ValueError(f"the runs of this table were evaluated or trained differently and cannot share a table: "
                         f"{listed}. Train them for one budget and evaluate them alike (sb3-humanaware eval RUN --episodes N "
                         "--human H [--deterministic]), or point --runs at runs of one protocol")
    return f"Evaluated: {next(iter(found))}.\n\n"


def _task_of(env: str) -> str:
    return env.split("/")[-1].removesuffix("-v0")


def make_table(number: int, records: list[Record], strict: bool = False) -> str:
    """One of the paper's tables (:data:`TABLES`) as Markdown; ``strict`` refuses incomplete rows."""
    if number not in TABLES:
        raise ValueError(f"unknown table {number}; valid: {sorted(TABLES)} ({TABLES})")
    if not records:
        raise ValueError("no evaluated runs found (run `sb3-humanaware eval` on the runs first)")
    by_env: dict[str, list[Record]] = defaultdict(list)
    for record in records:
        by_env[record["run"]["env"]].append(record)
    if number == 1:
        parts = [(env, rs, _label) for env, rs in sorted(by_env.items())]
    elif number in (2, 3):
        keep = (lambda e: e.endswith("Sawyer-v0")) if number == 2 else (lambda e: "/Feeding" in e)
        parts = [(_task_of(env), rs, _label) for env, rs in sorted(by_env.items()) if keep(env)]
    else:
        key = _ABLATION_KEYS[number]
        parts = []
        for env, rs in sorted(by_env.items()):
            by_changes: dict[str, list[Record]] = defaultdict(list)
            for record in rs:
                if record["run"]["algo"] == "humanaware_ppo":
                    by_changes[_other_changes(record["run"], key)].append(record)
            for changes in sorted(by_changes):  # "" (the defaults) first
                title = env if not changes else f"{env}, all runs with {changes}"
                parts.append((title, by_changes[changes], lambda run, key=key: f"{key}={_value(run, key)}"))
    if not parts:
        raise ValueError(f"no runs fit table {number} ({TABLES[number]})")
    protocol = _protocol_line([record for _, rs, _ in parts for record in rs])
    blocks = [_block(title, rs, row_key, strict) for title, rs, row_key in parts]
    return f"### Table {number}: {TABLES[number]}\n\n" + protocol + "\n".join(blocks)
