"""A study's results kept in the repository: a small folder per run, and the report made from them alone.

:func:`collect` copies from a trained and evaluated run folder what a reader needs to recompute every number,
into ``<results>/<study>/<label>/<env-name>/<setting>/seed<k>/``:

- ``run.json``, ``config.yml``, ``environment.json``, ``compute.json``: what ran, on which starts, at what cost;
- every evaluation, ``eval*.json`` with its ``eval*_episodes.csv`` (``eval.json`` is the study's primary one);
- ``training.csv``: the training curve, its episodes' means in bins of steps;
- ``summary.json``: steps, wall and CPU hours, the last 100 training episodes' means and, for HumanAwarePPO, the
  estimate's last instruments (cos and scale against the true weights, the preference term's correlation with
  the true one, whether the spread cap binds, the answers asked). The true weights reach these instruments only
  through the logger, never the robot.

:func:`report` reads only such folders. The unit of analysis is the training seed: a run contributes the mean
over its evaluation episodes; an arm's cell is the mean over its seeds with a 95 % Student-t interval; a
difference between arms is Welch's interval over the two sets of seeds. The headroom of a setting is
co-opt − PPO (``ppo_coopt`` is PPO trained on the person's own reward: the oracle); an arm's share of it is
(arm − PPO) / (co-opt − PPO), given where the headroom is positive.
"""
from __future__ import annotations

import csv
import io
import json
import math
import shutil
from collections import Counter, defaultdict
from pathlib import Path
from typing import Any, Iterator

import numpy as np
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from sb3_humanaware.common.files import atomic_path, write_atomically
from sb3_humanaware.experiments import tables
from sb3_humanaware.experiments.evaluation import COLUMNS, markdown_table, mean_ci, t_quantile_95
from sb3_humanaware.experiments.runs import (
    COMPUTE_FILE,
    ENVIRONMENT_FILE,
    compute_record,
    env_name,
    read_spec,
    recent_training,
    trained_steps,
    training_episodes,
)

SUMMARY = "summary.json"
TRAINING_CURVE = "training.csv"
CURVE_BIN = 20_000  # steps per row of training.csv
ORACLE, BASELINE = "ppo_coopt", "ppo"
#: TensorBoard scalars kept from a HumanAwarePPO run: the last value of each.
INSTRUMENTS = ("utility/cos_true", "utility/scale_true", "utility/term_correlation", "utility/spread_capped",
               "utility/queries", "utility/confidence", "utility/cos_true_prior_mean")
_COPIED = ("run.json", "config.yml", ENVIRONMENT_FILE, COMPUTE_FILE)


def _tensorboard(folder: Path) -> tuple[float, dict[str, float]]:
    """The run's training wall hours (first to last event of each start, summed) and its instruments' last values."""
    seconds, last = 0.0, {}
    for events in sorted({path.parent for path in folder.glob("tb/**/events.out.tfevents.*")}):
        accumulator = EventAccumulator(str(events), size_guidance={"scalars": 0}).Reload()
        tags = accumulator.Tags()["scalars"]
        times = [event.wall_time for tag in tags for event in accumulator.Scalars(tag)]
        if times:
            seconds += max(times) - min(times)
        for tag in INSTRUMENTS:
            if tag in tags:
                event = max(accumulator.Scalars(tag), key=lambda e: e.step)
                if tag not in last or event.step >= last[tag][0]:
                    last[tag] = (event.step, event.value)
    return seconds / 3600, {tag.removeprefix("utility/"): value for tag, (_, value) in last.items()}


def training_wall_hours(folder: str | Path) -> float:
    """Hours from the first to the last TensorBoard event of each of the run's starts, summed."""
    return _tensorboard(Path(folder))[0]


def curve_csv(episodes: list[dict[str, float]], bin_steps: int = CURVE_BIN) -> str:
    """The training episodes' means per bin of ``bin_steps`` steps (the bin's last step, its episode count)."""
    bins: dict[int, list[dict[str, float]]] = defaultdict(list)
    for row in episodes:
        bins[int(math.ceil(row["timesteps"] / bin_steps)) * bin_steps].append(row)
    keys = [key for key, _ in COLUMNS]
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(["steps", "episodes", *keys])
    for end in sorted(bins):
        rows = bins[end]
        writer.writerow([end, len(rows), *(f"{np.mean([r[k] for r in rows]):.4f}" for k in keys)])
    return out.getvalue()


def run_summary(folder: str | Path) -> dict[str, Any]:
    """What ``summary.json`` holds for a run folder (see the module's docstring)."""
    folder = Path(folder)
    wall, instruments = _tensorboard(folder)
    starts = compute_record(folder)
    return {
        "steps": trained_steps(folder),
        "starts": len(starts),
        "wall_hours": round(wall, 4),
        "cpu_hours": round(sum(s["cpu_s"] for s in starts) / 3600, 4) if starts else None,
        "training_last_100": {key: round(value, 4) for key, value in recent_training(folder).items()},
        "estimate": {key: round(value, 6) for key, value in instruments.items()},
    }


def collect(run: str | Path, results: str | Path, study: str) -> Path:
    """Copy an evaluated run's summary into ``<results>/<study>/...``; return that folder. Refuses a run without
    a final evaluation (``eval.json``) or whose destination holds another run."""
    run = Path(run)
    spec = read_spec(run)
    if not (run / "eval.json").is_file():
        raise FileNotFoundError(f"{run} has no eval.json; evaluate it first (sb3-humanaware eval {run} --replace)")
    out = Path(results) / study / spec.label / env_name(spec.env) / spec.setting / f"seed{spec.seed}"
    if (out / "run.json").is_file() and read_spec(out) != spec:
        raise ValueError(f"{out} holds another run ({read_spec(out)}); collect into another study")
    out.mkdir(parents=True, exist_ok=True)
    for name in [*_COPIED, *(p.name for p in run.glob("eval*.json")), *(p.name for p in run.glob("eval*_episodes.csv"))]:
        if (run / name).is_file():
            with atomic_path(out / name) as temporary:
                shutil.copyfile(run / name, temporary)
    write_atomically(out / TRAINING_CURVE, curve_csv(training_episodes(run)))
    write_atomically(out / SUMMARY, json.dumps(run_summary(run), indent=2))
    return out


# ------------------------------------------------------------------------------------------------- the report
def _records(results: Path, evaluation: str) -> list[dict[str, Any]]:
    """Per collected run: its spec, its ``evaluation`` record's per-metric means and its summary."""
    records = []
    for path in sorted(results.glob(f"**/{evaluation}.json")):
        data = json.loads(path.read_text())
        summary = path.parent / SUMMARY
        records.append({"episodes": data.get("episodes", []), "run": data["run"], "protocol": data["protocol"], "seed_of_starts": data["seed"],
                        "means": {key: value[0] for key, value in data["summary"].items()},
                        "summary": json.loads(summary.read_text()) if summary.is_file() else {},
                        "starts": compute_record(path.parent)})
    return records


def welch(a: list[float], b: list[float]) -> tuple[float, float]:
    """mean(b) − mean(a) and the half-width of Welch's 95 % interval (nan with fewer than two of either)."""
    if len(a) < 2 or len(b) < 2:
        return float(np.mean(b) - np.mean(a)) if a and b else math.nan, math.nan
    va, vb = np.var(a, ddof=1) / len(a), np.var(b, ddof=1) / len(b)
    if va + vb == 0:
        return float(np.mean(b) - np.mean(a)), 0.0
    dof = (va + vb) ** 2 / (va ** 2 / (len(a) - 1) + vb ** 2 / (len(b) - 1))
    return float(np.mean(b) - np.mean(a)), float(t_quantile_95(max(1, int(dof))) * math.sqrt(va + vb))


def _over_seeds(values: list[float]) -> tuple[float, float]:
    """Mean over seeds and its 95 % half-width; no interval (nan) from one seed."""
    mean, half = mean_ci(values)
    return mean, half if len(values) > 1 else math.nan


def _cell(mean: float, half: float, digits: int = 1) -> str:
    if math.isnan(mean):
        return "–"
    return f"{mean:.{digits}f}" + ("" if math.isnan(half) else f" ± {half:.{digits}f}")


def _by_condition(records: list[dict[str, Any]]) -> dict[tuple[str, str], dict[str, list[dict[str, Any]]]]:
    groups: dict[tuple[str, str], dict[str, list[dict[str, Any]]]] = defaultdict(lambda: defaultdict(list))
    for record in records:
        run = record["run"]
        groups[(run["env"], run["setting"])][run["name"] or run["algo"]].append(record)
    return groups


def _values(records: list[dict[str, Any]], key: str = "human_reward") -> list[float]:
    return [r["means"][key] for r in sorted(records, key=lambda r: r["run"]["seed"])]


def headroom_table(records: list[dict[str, Any]]) -> str:
    """Per (env, setting): PPO and co-opt human reward over seeds, the headroom co-opt − PPO, and PPO's weighted
    preference penalties (the five penalty columns summed): the most that serving the preference can win back
    without more task reward, so a setting where they are small has little headroom whatever the method."""
    penalties = [key for key, _ in COLUMNS if key.startswith("penalty_")]
    rows = []
    for (env, setting), arms in sorted(_by_condition(records).items()):
        ppo, oracle = _values(arms.get(BASELINE, [])), _values(arms.get(ORACLE, []))
        if not ppo and not oracle:
            continue
        stakes = [sum(r["means"][key] for key in penalties) for r in arms.get(BASELINE, [])]
        rows.append([env.removeprefix("humanaware/"), setting, f"{len(ppo)} / {len(oracle)}",
                     _cell(*_over_seeds(ppo)) if ppo else "–", _cell(*_over_seeds(oracle)) if oracle else "–",
                     _cell(*welch(ppo, oracle)) if ppo and oracle else "–",
                     _cell(*_over_seeds(stakes)) if stakes else "–"])
    return markdown_table(["env", "setting", "seeds (PPO / co-opt)", "PPO", "co-opt", "headroom",
                           "PPO's weighted penalties"], rows)


def settings_with_headroom(results: str | Path, env: str, seeds: tuple[int, ...], at_least: float,
                           evaluation: str = "eval") -> dict[str, float]:
    """The settings of ``env`` whose headroom reaches ``at_least``, with that headroom: the mean over ``seeds`` of
    co-opt − PPO human reward (each seed's ``evaluation``), for settings where both arms have every one of
    ``seeds`` collected; other settings are not measured yet and not returned. Only ``seeds`` count, so that
    later seeds of the two arms (a confirmatory stage's) do not change a decision already taken."""
    collected = Path(results)
    records = _records(collected, evaluation) if collected.is_dir() else []
    chosen = {}
    for (run_env, setting), arms in sorted(_by_condition(records).items()):
        if run_env != env:
            continue
        ppo, oracle = ({r["run"]["seed"]: r["means"]["human_reward"] for r in arms.get(arm, [])}
                       for arm in (BASELINE, ORACLE))
        if all(seed in ppo and seed in oracle for seed in seeds):
            headroom = float(np.mean([oracle[seed] - ppo[seed] for seed in seeds]))
            if headroom >= at_least:
                chosen[setting] = headroom
    return chosen


_PAIRED = ["human_reward", "task_reward", *(key for key, _ in COLUMNS if key.startswith("penalty_"))]
_PAIRED_REST = ["task reward", *(dict(COLUMNS)[key] for key in _PAIRED[2:])]  # the headers after the human reward's


def _pairs(records: list[dict[str, Any]], arm: str) -> Iterator[tuple[tuple[str, str, int], dict[str, np.ndarray]]]:
    """Per (env, setting) and training seed that both PPO and ``arm`` have: arm − PPO per metric, episode by
    episode on the same starts."""
    for (env, setting), arms in sorted(_by_condition(records).items()):
        theirs = {r["run"]["seed"]: r for r in arms.get(arm, [])}
        for ppo in sorted(arms.get(BASELINE, []), key=lambda r: r["run"]["seed"]):
            seed = ppo["run"]["seed"]
            a, b = ppo["episodes"], theirs[seed]["episodes"] if seed in theirs else []
            if a and len(a) == len(b):  # (not a record without its episodes)
                yield (env, setting, seed), {key: np.array([y[key] - x[key] for x, y in zip(a, b)]) for key in _PAIRED}


def _paired_cells(differences: dict[str, np.ndarray]) -> list[str]:
    """The human reward's mean difference ± 95 %, the share of starts where it is above 0, the other metrics'."""
    return [_cell(*mean_ci(differences["human_reward"])), f"{np.mean(differences['human_reward'] > 0):.0%}",
            *(_cell(*mean_ci(differences[key]), digits=2) for key in _PAIRED[1:])]


def paired_headroom_table(records: list[dict[str, Any]]) -> str:
    """Per (env, setting) and training seed that both PPO and co-opt have: co-opt − PPO episode by episode on the
    same starts (mean ± 95 % Student-t over the episode pairs), the share of starts where co-opt's human reward is
    higher, and the same difference for the task reward and each penalty. Within one seed only: the seeds'
    spread is the headroom table's."""
    rows = [[env.removeprefix("humanaware/"), setting, str(seed), str(len(d["human_reward"])), *_paired_cells(d)]
            for (env, setting, seed), d in _pairs(records, ORACLE)]
    return (markdown_table(["env", "setting", "seed", "episodes", "human reward", "co-opt higher", *_PAIRED_REST],
                           rows) if rows else "(no seed with both PPO and co-opt)")


def paired_arms_table(records: list[dict[str, Any]]) -> str:
    """The other arms against PPO, as :func:`paired_headroom_table` sets co-opt against it, with each arm's share of
    its seed's paired headroom (co-opt − PPO on the same starts, where co-opt has that seed and is above PPO): a
    share within one seed and on these starts; the spread between seeds is the arms table's."""
    headroom = {where: float(np.mean(d["human_reward"])) for where, d in _pairs(records, ORACLE)}
    arms = {r["run"]["name"] or r["run"]["algo"] for r in records} - {BASELINE, ORACLE}
    pairs = sorted([(where, arm, d) for arm in arms for where, d in _pairs(records, arm)],
                   key=lambda pair: pair[:2])  # by (env, setting, seed), then arm
    rows = []
    for (env, setting, seed), arm, d in pairs:
        room = headroom.get((env, setting, seed), math.nan)
        share = f"{np.mean(d['human_reward']) / room:.0%}" if room > 0 else "–"
        cells = _paired_cells(d)
        rows.append([env.removeprefix("humanaware/"), setting, str(seed), str(len(d["human_reward"])), arm,
                     *cells[:2], share, *cells[2:]])
    return (markdown_table(["env", "setting", "seed", "episodes", "arm", "human reward − PPO", "arm higher",
                            "share of the seed's headroom", *_PAIRED_REST], rows)
            if rows else "(no other arm has a seed that PPO has)")


def arms_table(records: list[dict[str, Any]]) -> str:
    """Per (env, setting) and arm: human reward, its difference to PPO, the share of the headroom (where co-opt is
    above PPO: a share of nothing is not one), success and the penalties (means over seeds)."""
    penalties = [key for key, _ in COLUMNS if key.startswith("penalty_")]
    rows = []
    for (env, setting), arms in sorted(_by_condition(records).items()):
        ppo, oracle = _values(arms.get(BASELINE, [])), _values(arms.get(ORACLE, []))
        headroom = float(np.mean(oracle) - np.mean(ppo)) if ppo and oracle else math.nan
        for label in sorted(arms, key=lambda name: (name != BASELINE, name != ORACLE, name)):
            values = _values(arms[label])
            delta = welch(ppo, values) if ppo and label != BASELINE else (math.nan, math.nan)
            share = delta[0] / headroom if headroom > 0 and label not in (BASELINE, ORACLE) else math.nan
            rows.append([env.removeprefix("humanaware/"), setting, label, str(len(values)), _cell(*_over_seeds(values)),
                         _cell(*delta), "–" if math.isnan(share) else f"{share:.0%}",
                         f"{np.mean(_values(arms[label], 'success')):.2f}",
                         *(f"{np.mean(_values(arms[label], key)):.2f}" for key in penalties)])
    names = dict(COLUMNS)
    return markdown_table(["env", "setting", "arm", "seeds", "human reward", "− PPO", "share of headroom", "success",
                           *(names[key] for key in penalties)], rows)


def estimate_table(records: list[dict[str, Any]]) -> str:
    """The HumanAwarePPO runs' last estimate instruments, run by run."""
    keys = ("cos_true", "cos_true_prior_mean", "scale_true", "term_correlation", "spread_capped", "queries")
    rows = [[r["run"]["env"].removeprefix("humanaware/"), r["run"]["setting"], r["run"]["name"] or r["run"]["algo"],
             str(r["run"]["seed"]), *(f"{r['summary']['estimate'][k]:.3f}" if k in r["summary"].get("estimate", {})
                                      else "–" for k in keys)]
            for r in records if r["summary"].get("estimate")]
    return markdown_table(["env", "setting", "arm", "seed", *keys], rows) if rows else "(no run with an estimate)"


def compute_table(records: list[dict[str, Any]]) -> str:
    """Per arm: runs, steps, training wall hours and CPU hours (core-hours), summed."""
    arms: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for record in records:
        arms[record["run"]["name"] or record["run"]["algo"]].append(record)
    rows = []
    for label, rs in sorted(arms.items()):
        cpu = [r["summary"].get("cpu_hours") for r in rs]
        rows.append([label, str(len(rs)), f"{sum(r['summary'].get('steps', 0) for r in rs):,}",
                     f"{sum(r['summary'].get('wall_hours', 0.0) for r in rs):.2f}",
                     f"{sum(c for c in cpu if c is not None):.2f}" + ("" if None not in cpu else
                                                                        f" ({cpu.count(None)} runs unmeasured)")])
    hosts = Counter(start.get("cpu", "not recorded") for record in records for start in record.get("starts", []))
    note = ("CPU of the training starts (CPU-hours compare only on one CPU; cloud hosts of one name differ up to "
            "2x in speed): " + "; ".join(f"{cpu}: {count}" for cpu, count in sorted(hosts.items())) + "."
            if hosts else "")
    return markdown_table(["arm", "runs", "steps", "training wall h", "CPU h"], rows) + (f"\n\n{note}" if note else "")


def runs_compute_table(records: list[dict[str, Any]]) -> str:
    """Run by run: its starts, training wall and CPU hours, and its speed in env steps trained per CPU-second (the
    steps of every start, those retrained after a checkpoint included, over the starts' CPU seconds), with the
    CPUs it ran on: the same run costs up to twice as many CPU-hours on one host as on another."""
    rows = []
    for r in sorted(records, key=lambda r: (r["run"]["env"], r["run"]["setting"], r["run"]["name"] or r["run"]["algo"],
                                            r["run"]["seed"])):
        starts, summary = r.get("starts", []), r["summary"]
        cpu_s = sum(start["cpu_s"] for start in starts)
        trained = sum(start["steps_to"] - start["steps_from"] for start in starts)
        cpus = Counter(start.get("cpu", "not recorded") for start in starts)
        rows.append([r["run"]["env"].removeprefix("humanaware/"), r["run"]["setting"], r["run"]["name"] or r["run"]["algo"],
                     str(r["run"]["seed"]), f"{summary.get('steps', 0):,}", str(len(starts) or "–"),
                     f"{summary.get('wall_hours', math.nan):.2f}", f"{summary.get('cpu_hours') or math.nan:.2f}",
                     f"{trained / cpu_s:.0f}" if cpu_s else "–",
                     "; ".join(f"{cpu} ({count})" for cpu, count in sorted(cpus.items())) or "–"])
    return markdown_table(["env", "setting", "arm", "seed", "steps", "starts", "training wall h", "CPU h",
                           "steps per CPU-s", "CPU (starts)"], rows)


def report(results: str | Path, evaluation: str = "eval", common: str | None = None,
           paper_tables: tuple[int, ...] = (1, 4)) -> str:
    """Markdown from the collected runs below ``results``: headroom, arms, the paper's tables ``paper_tables``
    (from the runs' ``eval.json``; :mod:`tables` says how), estimates, compute; ``common`` names a second
    evaluation (with one common person) whose arms table follows the primary one."""
    results = Path(results)
    records = _records(results, evaluation)
    if not records:
        raise ValueError(f"no collected runs with {evaluation}.json below {results} "
                         "(sb3-humanaware results collect RUN --study NAME)")
    protocols = {json.dumps(r["protocol"], sort_keys=True) for r in records}
    seeds_of_starts = {r["seed_of_starts"] for r in records}
    if len(protocols) > 1 or len(seeds_of_starts) > 1:
        raise ValueError(f"the runs' {evaluation}.json were evaluated differently ({sorted(protocols)}, first seeds "
                         f"{sorted(seeds_of_starts)}); evaluate them alike")
    protocol = records[0]["protocol"]
    parts = [f"Evaluation `{evaluation}`: {protocol['episodes']} episodes from seed {records[0]['seed_of_starts']} "
             f"(the same starts for every run), person `{protocol['human']}`, actions {protocol['actions']}; mean ± 95 % "
             "interval over training seeds.", "### Headroom: co-opt − PPO", headroom_table(records),
             "### The headroom within each seed, episode by episode on the same starts", paired_headroom_table(records),
             "### The other arms against PPO within each seed, on the same starts", paired_arms_table(records),
             "### Arms", arms_table(records)]
    if common:
        others = _records(results, common)
        if others:
            parts += [f"### Arms with one common person (`{common}`: person `{others[0]['protocol']['human']}`)",
                      arms_table(others), "### The headroom within each seed with the common person",
                      paired_headroom_table(others), "### The other arms against PPO within each seed with the common "
                      "person", paired_arms_table(others)]
    for number in paper_tables:  # the paper's layouts, settings averaged (tables.py says how a cell is made)
        try:
            parts.append(tables.make_table(number, tables.collect(results)))
        except ValueError as why:
            parts.append(f"### Table {number}\n\nNot made: {why}.")
    parts += ["### The estimate at the end of training", estimate_table(records),
              "### Compute", compute_table(records), "### Compute, run by run", runs_compute_table(records)]
    return "\n\n".join(parts) + "\n"
