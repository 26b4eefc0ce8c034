"""The results report's arithmetic: seeds are the unit, differences use Welch's interval, headroom shares."""
from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path

import numpy as np
import pytest

from sb3_humanaware.experiments import results
from sb3_humanaware.experiments.runs import run_entry


def test_welch_interval_by_hand():
    # means 2 and 6; variances of the means 1/3 and 4/3; Welch dof 50/17 -> 2 -> t 4.303
    difference, half = results.welch([1.0, 2.0, 3.0], [4.0, 6.0, 8.0])
    assert difference == 4.0 and half == pytest.approx(4.303 * math.sqrt(5 / 3))
    assert math.isnan(results.welch([1.0], [2.0, 3.0])[1])


def _record(folder, algo, seed, human_reward, name="", episodes=4, first_seed=2000, setting="setting1"):
    run = {"algo": algo, "env": "humanaware/FeedingSawyer-v0", "setting": setting, "seed": seed,
           "timesteps": 300000, "name": name, "params": {}, "config": None}
    out = folder / (name or algo) / "humanaware-FeedingSawyer-v0" / setting / f"seed{seed}"
    out.mkdir(parents=True)
    summary = {key: [value, value, value] for key, value in
               {"human_reward": human_reward, "success": 1.0, "penalty_particle_hit": 0.0,
                "penalty_force_nontarget": 0.0, "penalty_high_forces": -1.0, "penalty_velocity": -1.0,
                "penalty_particle_velocity": -10.0, "task_reward": 140.0}.items()}
    protocol = {"human": "co-trained", "episodes": episodes, "actions": "sampled", "terminate_on_success": True}
    (out / "eval.json").write_text(json.dumps({"run": run, "protocol": protocol, "seed": first_seed,
                                               "summary": summary, "episodes": []}))
    (out / "summary.json").write_text(json.dumps({"steps": 300000, "wall_hours": 0.5, "cpu_hours": 0.5,
                                                  "estimate": {"cos_true": 0.9} if algo == "humanaware_ppo" else {}}))


def test_headroom_and_its_share_are_over_seeds(tmp_path):
    for seed, (ppo, oracle, ours) in enumerate([(100.0, 120.0, 110.0), (102.0, 118.0, 112.0)]):
        _record(tmp_path, "ppo", seed, ppo)
        _record(tmp_path, "ppo_coopt", seed, oracle)
        _record(tmp_path, "humanaware_ppo", seed, ours)
    text = results.report(tmp_path)
    # headroom 119 - 101 = 18 (Welch: dof 2, t 4.303, s.e. √2); ours 111 - 101 = 10, a share of 56 %
    # PPO's weighted penalties: -1 - 1 - 10 = -12 on both seeds
    assert "| FeedingSawyer-v0 | setting1 | 2 / 2 | 101.0 ± 12.7 | 119.0 ± 12.7 | 18.0 ± 6.1 | -12.0 ± 0.0 |" in text
    assert "| FeedingSawyer-v0 | setting1 | humanaware_ppo | 2 | 111.0 ± 12.7 | 10.0 ± 6.1 | 56% |" in text
    assert text.index("| ppo | 2 |") > 0 and "| humanaware_ppo | 0 | 0.900 |" in text
    assert "| setting1 | ppo_coopt | 2 | 119.0 ± 12.7 | 18.0 ± 6.1 | – |" in text  # the oracle's share is no news


def test_each_runs_compute_counts_the_steps_of_every_start_over_their_cpu_seconds(tmp_path):
    _record(tmp_path, "ppo", 0, 100.0)
    _record(tmp_path, "ppo_coopt", 0, 110.0)  # from before compute.json: no speed, no CPU
    starts = [{"wall_s": 110.0, "cpu_s": 100.0, "steps_from": 0, "steps_to": 12000},  # resumed at its checkpoint:
              {"wall_s": 320.0, "cpu_s": 300.0, "steps_from": 10000, "steps_to": 30000, "cpu": "EPYC (model 17)"}]
    (tmp_path / "ppo" / "humanaware-FeedingSawyer-v0" / "setting1" / "seed0" / "compute.json").write_text(json.dumps(starts))
    table = results.report(tmp_path).split("### Compute, run by run")[1]
    # (12000 + 20000) steps over 400 CPU-s: 80 per CPU-s; the summary's 300,000 steps and hours as collected
    assert "| FeedingSawyer-v0 | setting1 | ppo | 0 | 300,000 | 2 | 0.50 | 0.50 | 80 | EPYC (model 17) (1); not recorded (1) |" in table
    assert "| FeedingSawyer-v0 | setting1 | ppo_coopt | 0 | 300,000 | – | 0.50 | 0.50 | – | – |" in table


def test_no_share_of_a_headroom_that_is_not_there(tmp_path):
    for algo, reward in (("ppo", 110.0), ("ppo_coopt", 108.0), ("humanaware_ppo", 112.0)):
        _record(tmp_path, algo, 0, reward)
    text = results.report(tmp_path)
    assert "| 1 / 1 | 110.0 | 108.0 | -2.0 | -12.0 |" in text  # one seed: no interval
    assert "| setting1 | humanaware_ppo | 1 | 112.0 | 2.0 | – |" in text


def test_confirmatory_settings_are_those_whose_headroom_over_the_given_seeds_reaches_the_bar(tmp_path):
    env = "humanaware/FeedingSawyer-v0"
    # setting1: co-opt − PPO = 6, 4, 6 -> 5.33; setting2: 5, 5, 4 -> 4.67; setting3: seed 2's oracle missing
    for setting, gaps in (("setting1", (6, 4, 6)), ("setting2", (5, 5, 4)), ("setting3", (9, 9, None))):
        for seed, gap in enumerate(gaps):
            _record(tmp_path, "ppo", seed, 100.0, setting=setting)
            if gap is not None:
                _record(tmp_path, "ppo_coopt", seed, 100.0 + gap, setting=setting)
    chosen = results.settings_with_headroom(tmp_path, env, (0, 1, 2), 5.0)
    assert list(chosen) == ["setting1"] and chosen["setting1"] == pytest.approx(16 / 3)
    assert results.settings_with_headroom(tmp_path, env, (0, 1), 5.0) == {"setting1": 5.0, "setting2": 5.0,
                                                                          "setting3": 9.0}  # the bar counts
    _record(tmp_path, "ppo", 3, 90.0)  # a later seed of PPO alone (a confirmatory one) changes nothing
    assert results.settings_with_headroom(tmp_path, env, (0, 1, 2), 5.0) == chosen
    assert results.settings_with_headroom(tmp_path, "humanaware/DrinkingSawyer-v0", (0,), 5.0) == {}
    assert results.settings_with_headroom(tmp_path / "none yet", env, (0,), 5.0) == {}


def test_runs_evaluated_differently_are_not_reported_together(tmp_path):
    _record(tmp_path, "ppo", 0, 100.0)
    _record(tmp_path, "ppo_coopt", 0, 120.0, first_seed=1000)
    with pytest.raises(ValueError, match="evaluated differently"):
        results.report(tmp_path)
    with pytest.raises(ValueError, match="no collected runs"):
        results.report(tmp_path / "nothing")


def _study_script(name):
    spec = importlib.util.spec_from_file_location(name, Path(__file__).parents[1] / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_committed_results_report_is_made_from_the_committed_results(tmp_path, monkeypatch):
    """docs/RESULTS.md's tables, all but the progress (which reads the runs in training), from results/ alone."""
    root = Path(__file__).parents[1]
    monkeypatch.chdir(root)
    fair = _study_script("fair_study")
    fair.STUDY.report(tmp_path / "RESULTS.md", fair.HEADER)
    tables = "\n\nEvaluation `eval`"
    made, committed = ((path.read_text().partition(tables)[2]) for path in (tmp_path / "RESULTS.md",
                                                                             root / "docs" / "RESULTS.md"))
    assert made and made == committed


def test_the_findings_training_table_of_a_finished_pair_is_the_curves_command_s(monkeypatch):
    """results/fair30/FINDINGS.md's setting1 table, recomputed from the committed episodes.csv of both runs."""
    root = Path(__file__).parents[1]
    monkeypatch.chdir(root)
    fair = _study_script("fair_study")
    table = fair.STUDY.curves("humanaware/FeedingSawyer-v0", "setting1", 0,
                              ["human_reward", "task_reward", "penalty_particle_velocity"],
                              arms=["ppo", "ppo_coopt"]).splitlines()
    findings = (root / "results" / "fair30" / "FINDINGS.md").read_text()
    assert len(table) == 13 and all(line in findings for line in table[:2] + table[3:])


def test_every_arm_of_the_fair_study_trains_the_same_ppo_with_only_its_own_change():
    fair = _study_script("fair_study")
    study = fair.STUDY
    entries = {arm: run_entry(study.spec(arm, fair.ENV, "setting2", 1)) for arm in study.arms}
    ppo_family = [arm for arm in study.arms if arm not in study.own_only]
    for key in ("n_envs", "n_steps", "batch_size", "n_epochs", "learning_rate", "gamma", "gae_lambda", "clip_range",
                "normalize", "n_timesteps", "env_kwargs"):  # (the policies: test_experiments.py)
        assert len({json.dumps(entries[arm][key], sort_keys=True) for arm in ppo_family}) == 1, key
    ours = entries["humanaware_ppo"]
    for arm, change in (("humanaware_ppo-replay", {"utility_kwargs": {**ours["utility_kwargs"], "feedback": "replay"}}),
                        ("queries_only", {"anticipation": False,
                                          "utility_kwargs": {**ours["utility_kwargs"], "feedback": "queries"}}),
                        ("humanaware_ppo-no_utility", {"utility": False}),
                        ("humanaware_ppo-no_anticipation", {"anticipation": False})):
        assert entries[arm] == {**ours, **change}, arm
    assert entries["ppo"]["env_kwargs"] == {"preference": "setting2"} and entries["ppo"]["n_timesteps"] == fair.BUDGET
    # the runs already trained keep their folders: the same RunSpec as before the study module
    assert study.spec("ppo", fair.ENV, "setting1", 0).folder("studies/fair30").as_posix() == \
        "studies/fair30/ppo/humanaware-FeedingSawyer-v0/setting1/seed0"
    assert study.spec("ppo", fair.ENV, "setting1", 0).params == {"n_envs": 1, "n_steps": 4000}


def test_the_table2_study_changes_only_the_water_of_drinking():
    table2 = _study_script("table2_study")
    study = table2.STUDY
    ppo, rigid = (run_entry(study.spec(arm, table2.DRINKING, "setting1", 0)) for arm in ("ppo", "ppo-rigid_water"))
    assert rigid == {**ppo, "env_kwargs": {"preference": "setting1", "water": "rigid_when_settled"}}
    assert ppo["n_timesteps"] == 1_000_000 and (ppo["n_envs"], ppo["n_steps"]) == (1, 4000)  # 4000-step rollouts
    assert run_entry(study.spec("ppo", table2.BED_BATHING, "setting1", 0))["n_timesteps"] == 2_000_000


def test_env_kwargs_of_a_run_add_to_the_setting_and_must_be_a_mapping():
    from sb3_humanaware.experiments.configs import ConfigError
    from sb3_humanaware.experiments.runs import RunSpec

    spec = RunSpec(algo="ppo", env="humanaware/FeedingSawyer-v0", setting="setting2",
                   params={"env_kwargs": {"impairment": "none"}})
    assert run_entry(spec)["env_kwargs"] == {"preference": "setting2", "impairment": "none"}
    with pytest.raises(ConfigError, match="env_kwargs must be a mapping"):
        run_entry(RunSpec(algo="ppo", env="humanaware/FeedingSawyer-v0", params={"env_kwargs": "water"}))


def test_the_headroom_within_a_seed_pairs_the_episodes_of_the_same_starts(tmp_path):
    keys = ("human_reward", "task_reward", "penalty_particle_hit", "penalty_force_nontarget", "penalty_high_forces",
            "penalty_velocity", "penalty_particle_velocity")
    for algo, rewards in (("ppo", [100.0, 110.0, 90.0]), ("ppo_coopt", [104.0, 111.0, 95.0]),
                          ("humanaware_ppo", [102.0, 110.0, 93.0])):
        _record(tmp_path, algo, 0, float(np.mean(rewards)), episodes=3)
        path = tmp_path / algo / "humanaware-FeedingSawyer-v0" / "setting1" / "seed0" / "eval.json"
        record = json.loads(path.read_text())
        record["episodes"] = [{**{key: 0.0 for key in keys}, "human_reward": r, "task_reward": r} for r in rewards]
        path.write_text(json.dumps(record))
    _record(tmp_path, "ppo", 1, 100.0, episodes=3)  # no co-opt run with seed 1: no row
    text = results.report(tmp_path)
    # differences 4, 1, 5: mean 10/3, sd 2.082, t(2) 4.303 -> ± 5.17; co-opt higher on all three starts
    assert "| FeedingSawyer-v0 | setting1 | 0 | 3 | 3.3 ± 5.2 | 100% | 3.33 ± 5.17 | 0.00 ± 0.00 |" in text
    assert "| setting1 | 1 | 3 |" not in text
    # the other arm on the same starts: differences 2, 0, 3 (mean 5/3, sd 1.528 -> ± 3.79), higher on 2 of 3;
    # its share of this seed's paired headroom (10/3): 50 %
    assert "| FeedingSawyer-v0 | setting1 | 0 | 3 | humanaware_ppo | 1.7 ± 3.8 | 67% | 50% | 1.67 ± 3.79 |" in text
