"""The paper's tables: one protocol per table, settings averaged per setting, complete rows, clean ablations."""
from __future__ import annotations

import json

import pytest
from humanaware_envs.preferences import PREFERENCE_SETTINGS

from sb3_humanaware.experiments.evaluation import COLUMNS
from sb3_humanaware.experiments.tables import collect, make_table

ENV = "humanaware/FeedingSawyer-v0"
PROTOCOL = {"human": "co-trained", "episodes": 20, "actions": "sampled", "terminate_on_success": True}


def record(algo="ppo", setting="setting1", seed=0, human_reward=10.0, success=0.5, params=None, name="",
           timesteps=500_000, protocol=None):
    means = {key: 0.0 for key, _ in COLUMNS}
    means.update(human_reward=human_reward, success=success)
    run = {"name": name, "algo": algo, "env": ENV, "setting": setting, "seed": seed, "timesteps": timesteps,
           "params": params or {}, "config": None}
    return {"run": run, "means": means, "protocol": protocol or PROTOCOL}


def row(table: str, label: str) -> list[str]:
    """The cells of the first row labelled ``label``."""
    for line in table.splitlines():
        cells = [c.strip() for c in line.strip("|").split("|")]
        if cells[0] == label:
            return cells
    raise AssertionError(f"no row {label!r} in\n{table}")


def test_settings_are_averaged_per_setting_first_and_the_interval_is_seed_noise_only():
    records = [record(setting=s, seed=k, human_reward=10.0 * i + 2.0 * k)
               for i, s in enumerate(PREFERENCE_SETTINGS) for k in (0, 1)]
    cells = row(make_table(1, records), "ppo")
    # per setting: mean 10 i + 1, within-setting deviations ±1 -> pooled variance 2 on 5 dof;
    # s.e. of the settings mean sqrt(2 * 5 * 1/2) / 5; t(5) = 2.571 -> 1.15; mean over settings 21
    assert cells[1:4] == ["5/5", "2", "21.00 ± 1.15"]


def test_unequal_seeds_weigh_each_setting_once_and_incomplete_rows_are_marked_or_refused():
    records = [record(setting="setting0", seed=k, human_reward=3.0 * k) for k in (0, 1, 2)]
    records.append(record(setting="setting1", seed=0, human_reward=30.0))
    table = make_table(1, records)
    cells = row(table, "ppo")
    # (3 + 30) / 2, where a plain mean over the 4 runs would say 9.75; the spread of setting0's seeds alone:
    # pooled variance 9 on 2 dof, s.e. sqrt(9 (1/3 + 1)) / 2, t(2) = 4.303 -> 7.45
    assert cells[1:4] == ["2/5!", "1-3!", "16.50 ± 7.45"]
    assert "missing setting2, setting3, setting4" in table and "different seeds in different settings" in table
    with pytest.raises(ValueError, match="incomplete: missing setting2"):
        make_table(1, records, strict=True)


def test_a_table_states_its_protocol_and_refuses_to_mix_protocols_or_budgets():
    records = [record(setting=s) for s in PREFERENCE_SETTINGS]
    assert "Evaluated: 20 episodes, person co-trained, sampled actions, episodes end on success, trained 500000 steps." \
        in make_table(1, records)
    scripted = {**PROTOCOL, "human": "scripted"}
    deterministic = {**PROTOCOL, "actions": "deterministic"}
    for other in (record(algo="td3", protocol=scripted), record(algo="td3", protocol=deterministic),
                  record(algo="td3", timesteps=100_000), record(algo="td3", protocol={**PROTOCOL, "episodes": 3})):
        with pytest.raises(ValueError, match="cannot share a table"):
            make_table(1, records + [other])


def test_a_record_without_a_protocol_is_refused_with_what_to_do(tmp_path):
    old = {"run": record()["run"], "human": "co-trained", "seed": 1000, "deterministic": False,
           "summary": {key: [1.0, 0.0] for key, _ in COLUMNS}, "episodes": [{}, {}, {}]}
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "eval.json").write_text(json.dumps(old))
    with pytest.raises(ValueError, match=r"a/eval.json records no evaluation protocol .* eval <run> --replace"):
        collect(tmp_path)


def test_ablation_rows_hold_only_runs_that_differ_in_the_tables_own_parameter():
    ours = [record("humanaware_ppo", setting=s, human_reward=1.0) for s in PREFERENCE_SETTINGS]
    no_utility = [record("humanaware_ppo", setting=s, human_reward=-5.0, params={"utility": False},
                         name="humanaware_ppo-no_utility") for s in PREFERENCE_SETTINGS]
    merge = [record("humanaware_ppo", setting=s, human_reward=50.0, params={"utility_kwargs": {"merge_ratio": 0.1}})
             for s in PREFERENCE_SETTINGS]
    explicit_default = [record("humanaware_ppo", setting=s, seed=1, human_reward=1.0, params={"utility_kwargs": {"merge_ratio": 1.0}})
                        for s in PREFERENCE_SETTINGS]
    baseline = [record("ppo", setting=s, human_reward=99.0) for s in PREFERENCE_SETTINGS]
    records = ours + no_utility + merge + explicit_default + baseline

    table4 = make_table(4, records)
    default_block = table4.split("all runs with")[0]
    assert row(default_block, "utility=True")[1:4] == ["5/5", "2", "1.00 ± 0.00"]  # not the merge_ratio=0.1 runs
    assert row(default_block, "utility=False")[3] == "-5.00 ± n/a"
    assert f"{ENV}, all runs with utility_kwargs.merge_ratio=0.1" in table4 and "99.00" not in table4

    table5 = make_table(5, records)
    default_block = table5.split("all runs with")[0]
    assert row(default_block, "utility_kwargs.merge_ratio=1.0")[1:4] == ["5/5", "2", "1.00 ± 0.00"]  # not the utility=False runs
    assert row(default_block, "utility_kwargs.merge_ratio=0.1")[3] == "50.00 ± n/a"
    assert f"{ENV}, all runs with utility=False" in table5


def test_table_marks_never_completed_tasks_and_rejects_unknown_tables():
    records = [record(setting=s, human_reward=-50.0, success=0.0) for s in PREFERENCE_SETTINGS]
    assert row(make_table(1, records), "ppo")[3:] == ["/", "/", "/", "/", "0.00 ± n/a"]
    with pytest.raises(ValueError, match="valid"):
        make_table(7, records)
