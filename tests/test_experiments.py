"""The experiments toolchain: configs, the rl-zoo entry point, the CLI (train/eval/table/plot/video/sweep)."""
from __future__ import annotations

import json

import numpy as np
import pytest
import yaml
from fake_env import one_torch_thread  # noqa: F401
from humanaware_envs.registration import ENV_IDS

from sb3_humanaware import cli, zoo
from sb3_humanaware.configs import ALGORITHMS, CONFIG_DIR, ConfigError, load_entry, load_file
from sb3_humanaware.evaluation import mean_ci
from sb3_humanaware.runs import RunSpec, final_model, latest_checkpoint, train_run
from sb3_humanaware.sweep import grid
from sb3_humanaware.tables import make_table

ENV = "humanaware/FeedingSawyer-v0"
TINY = ["n_steps:200", "batch_size:100", "n_epochs:1"]
pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


@pytest.mark.parametrize("algo", sorted(ALGORITHMS))
def test_every_packaged_file_has_a_valid_entry_for_every_env_id(algo):
    data = load_file(CONFIG_DIR / f"{algo}.yml")
    assert set(ENV_IDS) <= set(data)
    for env_id in ENV_IDS:
        assert load_entry(algo, env_id)["n_timesteps"] > 0


def test_bad_files_name_the_key_or_value(tmp_path):
    entry = yaml.safe_load((CONFIG_DIR / "humanaware_ppo.yml").read_text())["default"]
    cases = [({**entry, "lerning_rate": 1e-3}, "lerning_rate"), ({**entry, "merge_ratio": 1.5}, "merge_ratio"),
             ({**entry, "n_envs": 0}, "n_envs"), ({**entry, "env_kwargs": {"preference": "setting9"}}, "setting9")]
    for bad, name in cases:
        path = tmp_path / "bad.yml"
        path.write_text(yaml.safe_dump({ENV: bad}))
        with pytest.raises(ConfigError, match=name):
            load_entry("humanaware_ppo", ENV, path)
    path.write_text("humanaware/FeedingSawyer-v0: !!python/object/apply:os.system ['true']\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_entry("ppo", ENV, path)
    with pytest.raises(ConfigError, match="no entry"):
        path.write_text(yaml.safe_dump({"other/Env-v0": entry}))
        load_entry("ppo", ENV, path)
    with pytest.raises(ConfigError, match="unknown env id"):
        train_run(RunSpec("ppo", "humanaware/Feeding-v0"), tmp_path)


def test_mean_ci_uses_student_t():
    mean, half = mean_ci([1.0, 2.0, 3.0])
    assert mean == 2.0 and half == pytest.approx(4.303 * 1.0 / np.sqrt(3), rel=1e-3)


def test_rl_zoo_train_and_enjoy_with_our_algorithm(tmp_path):
    zoo.main(["train", "--algo", "humanaware_ppo", "--env", ENV, "-n", "400", "-f", str(tmp_path), "--eval-freq", "-1",
              "-params", "n_steps:200", "batch_size:100", "n_epochs:1"])
    run = tmp_path / "humanaware_ppo" / "humanaware-FeedingSawyer-v0_1"
    assert (run / "humanaware-FeedingSawyer-v0.zip").is_file()
    zoo.main(["enjoy", "--algo", "humanaware_ppo", "--env", ENV, "-f", str(tmp_path), "--no-render", "-n", "20"])
    with pytest.raises(SystemExit, match="unknown command"):
        zoo.main(["fly"])


def test_cli_train_resume_eval_table_plot_video(tmp_path, capsys):
    runs = str(tmp_path)
    cli.main(["train", "--algo", "ppo", "--timesteps", "400", "--runs", runs, "--save-freq", "200", "--no-progress",
              "--params", *TINY])
    folder = tmp_path / "ppo" / "humanaware-FeedingSawyer-v0" / "setting1" / "seed0"
    assert final_model(folder) is not None and (folder / "human.zip").is_file()
    assert latest_checkpoint(folder)[1] == 400
    # an interrupted longer run resumes from the checkpoint and continues the step counter
    final_model(folder).unlink()
    spec = json.loads((folder / "run.json").read_text())
    (folder / "run.json").write_text(json.dumps({**spec, "timesteps": 600}))
    cli.main(["train", "--algo", "ppo", "--timesteps", "600", "--runs", runs, "--save-freq", "200", "--no-progress",
              "--params", *TINY])
    assert final_model(folder).parent.name.endswith("_2") and latest_checkpoint(folder)[1] == 600
    cli.main(["run", "--algo", "humanaware_ppo", "--timesteps", "800", "--runs", runs, "--no-progress", "--episodes", "1",
              "--params", *TINY, "anticipation_interval:1", "utility_interval:1", "counterfactual_episodes:1"])
    ours = tmp_path / "humanaware_ppo" / "humanaware-FeedingSawyer-v0" / "setting1" / "seed0"
    assert (ours / "curves.png").is_file() and (ours / "weights.png").is_file()
    for run in (folder, ours):
        cli.main(["eval", str(run), "--episodes", "2", "--csv", str(run / "x.csv"), "--markdown", str(run / "x.md")])
        record = json.loads((run / "eval.json").read_text())
        assert len(record["episodes"]) == 2 and set(record["summary"]) >= {"human_reward", "success"}
        assert (run / "x.csv").read_text().count("\n") == 3
    capsys.readouterr()
    with pytest.raises(SystemExit, match="cannot share a table: .*trained 600 steps.*trained 800 steps"):
        cli.main(["table", "--runs", runs, "--table", "1"])  # the two runs had different budgets
    cli.main(["table", "--runs", str(tmp_path / "humanaware_ppo"), "--table", "1", "--out", str(tmp_path / "t1.md")])
    table = capsys.readouterr().out
    assert "| humanaware_ppo | 1/5! | 1 |" in table
    assert "Evaluated: 2 episodes, person co-trained, sampled actions, episodes end on success" in table
    assert "merge_ratio=0.3" in make_table(5, __import__("sb3_humanaware.tables").tables.collect(runs))
    cli.main(["plot", "--runs", runs, "--out", str(tmp_path / "curves.png")])
    cli.main(["plot", "--weights", str(ours), "--out", str(tmp_path / "w.png")])
    cli.main(["video", str(ours), "--out", str(tmp_path / "episode.gif")])
    for name in ("curves.png", "w.png", "episode.gif", "t1.md"):
        assert (tmp_path / name).stat().st_size > 1000 or name == "t1.md"
    with pytest.raises(SystemExit, match="mp4"):
        cli.main(["video", str(ours), "--out", str(tmp_path / "episode.avi")])
    with pytest.raises(SystemExit, match="other arguments"):
        cli.main(["train", "--algo", "ppo", "--timesteps", "999", "--runs", runs, "--params", *TINY])


def test_sweep_grid_covers_every_combination():
    specs = grid(["ppo", "humanaware_ppo"], [ENV], ["setting0", "setting1"], [0, 1, 2], 1000, {"n_steps": 200})
    assert len({(s.algo, s.setting, s.seed) for s in specs}) == len(specs) == 12
    assert all(s.params == {"n_steps": 200} and s.timesteps == 1000 for s in specs)


def test_sweep_runs_train_and_eval_jobs_on_a_local_ray(tmp_path):
    cli.main(["sweep", "--algos", "ppo", "--seeds", "3", "--timesteps", "200", "--episodes", "1",
              "--runs", str(tmp_path), "--num-cpus", "1", "--params", *TINY])
    evaluated = sorted(tmp_path.glob("ppo/*/setting1/seed*/eval.json"))
    assert [p.parent.name for p in evaluated] == ["seed3"]
