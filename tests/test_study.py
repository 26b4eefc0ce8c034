"""A study's plan: which runs are done, paused, training or still to start, and what its commands print."""
from __future__ import annotations

import json
import os
import signal
import sys
import threading
import time
import zipfile
from dataclasses import asdict
from pathlib import Path

import pytest

from sb3_humanaware.experiments import locks, results
from sb3_humanaware.experiments.locks import held, run_lock
from sb3_humanaware.experiments.study import Run, Stage, Study

ENV = "humanaware/FeedingSawyer-v0"


def _study(tmp_path: Path) -> Study:
    return Study(name="demo", pilot="demo-pilot", arms={"ppo": ("ppo", {}), "ours": ("humanaware_ppo", {"utility": False})},
                 budgets={ENV: 3000}, shared={"n_envs": 1, "n_steps": 1000}, episodes=2,
                 runs_root=tmp_path / "studies", results_root=tmp_path / "results",
                 stages=(Stage("pilot", ("ppo",), (ENV,), ("setting1",), (0,), budget=9000),
                         Stage("main", ("ppo", "ours"), (ENV,), ("setting1",), (0, 1))))


def _started(study: Study, run: Run) -> Path:
    spec = study.spec(*run)
    folder = spec.folder(study.runs_root / study.study_of(spec))
    folder.mkdir(parents=True)
    (folder / "run.json").write_text(json.dumps(asdict(spec)))
    return folder


def test_states_and_the_next_runs_follow_the_plan(tmp_path):
    study = _study(tmp_path)
    planned = [run for _, run in study.planned()]
    assert planned == [Run("ppo", ENV, "setting1", 0, 9000), Run("ppo", ENV, "setting1", 0), Run("ours", ENV, "setting1", 0),
                       Run("ppo", ENV, "setting1", 1), Run("ours", ENV, "setting1", 1)]
    pilot, first, second = planned[:3]
    assert study.spec(*pilot).timesteps == 9000 and study.spec(*first).timesteps == 3000
    assert study.spec(*second).params == {"n_envs": 1, "n_steps": 1000, "utility": False}
    assert {study.state(run) for run in planned} == {"to start"}

    folder = _started(study, second)  # started, then stopped: paused, and first in line
    assert study.state(second) == "paused at 0k"
    assert study.next_runs(2) == [second, pilot]
    with run_lock(folder):  # a live process holds it: neither paused nor to start
        assert held(folder) and study.state(second) == "training, at 0k"
        assert second not in study.next_runs(5)
    assert not held(folder)

    spec = study.spec(*pilot)  # the pilot's runs and results are its own study's
    assert _started(study, pilot).is_relative_to(study.runs_root / "demo-pilot")
    done = study.results_root / "demo-pilot" / "ppo" / "humanaware-FeedingSawyer-v0" / "setting1" / "seed0"
    done.mkdir(parents=True)
    (done / results.SUMMARY).write_text("{}")
    assert study.state(pilot) == "done" and spec.label == "ppo"
    assert study.command(pilot) == "run ppo --setting setting1 --seed 0 --budget 9000"
    table = study.progress()
    assert "| pilot (9k) | ppo | FeedingSawyer-v0 | setting1 | 0 | – | – |" in table
    assert "| main | ours | FeedingSawyer-v0 | setting1 | – | 0 (paused at 0k) | 1 |" in table


def test_a_study_refuses_what_it_does_not_have(tmp_path):
    with pytest.raises(ValueError, match="stage 'main' names \\['td3'\\]"):
        Study(name="x", arms={"ppo": ("ppo", {})}, budgets={ENV: 10},
              stages=(Stage("main", ("ppo", "td3"), (ENV,), ("setting1",), (0,)),))
    study = Study(name="x", arms={"ppo": ("ppo", {})}, budgets={ENV: 10}, stages=(), runs_root=tmp_path)
    with pytest.raises(ValueError, match="unknown arm 'td3'; the study's arms: ppo"):
        study.spec("td3", ENV, "setting1", 0)
    with pytest.raises(ValueError, match="has no pilot"):
        study.run("ppo", ENV, "setting1", 0, budget=20)


def test_the_run_command_says_what_is_wrong_in_one_line_as_sb3_humanaware_does(tmp_path):
    study = Study(name="x", arms={"ppo": ("ppo", {})}, budgets={ENV: 10}, stages=(), runs_root=tmp_path)
    with pytest.raises(SystemExit) as refused:  # sys.exit(message): the message on stderr, exit status 1
        study.main(["run", "ppo", "--setting", "setting1", "--seed", "0", "--budget", "20"])
    assert refused.value.code == ("x run: x trains humanaware/FeedingSawyer-v0 for 10 steps and has no pilot for "
                                  "other budgets")


def _collected(study: Study, results_of: str, arm: str, human_reward: float) -> None:
    """A collected run of ``arm`` (seed 0) below ``results/<results_of>/`` whose evaluation means ``human_reward``."""
    spec = study.spec(arm, ENV, "setting1", 0)
    out = study.results_root / results_of / arm / "humanaware-FeedingSawyer-v0" / "setting1" / "seed0"
    out.mkdir(parents=True)
    means = {key: 0.0 for key in ("success", "task_reward", "penalty_particle_hit", "penalty_force_nontarget",
                                  "penalty_high_forces", "penalty_velocity", "penalty_particle_velocity")}
    (out / "eval.json").write_text(json.dumps({
        "run": {**asdict(spec), "name": ""}, "seed": 2000, "episodes": [],
        "protocol": {"human": "co-trained", "episodes": 2, "actions": "sampled", "terminate_on_success": True},
        "summary": {key: [value] * 3 for key, value in {**means, "human_reward": human_reward}.items()}}))
    (out / results.SUMMARY).write_text(json.dumps({"steps": spec.timesteps, "wall_hours": 0.1, "cpu_hours": 0.1}))


def test_the_report_adds_the_pilots_tables_once_it_has_runs(tmp_path):
    study = Study(name="demo", pilot="demo-pilot", arms={"ppo": ("ppo", {}), "ppo_coopt": ("ppo_coopt", {})},
                  budgets={ENV: 3000}, runs_root=tmp_path / "studies", results_root=tmp_path / "results",
                  stages=(Stage("pilot", ("ppo", "ppo_coopt"), (ENV,), ("setting1",), (0,), budget=9000),
                          Stage("main", ("ppo", "ppo_coopt"), (ENV,), ("setting1",), (0,))))
    _collected(study, "demo", "ppo", 100.0)
    _collected(study, "demo", "ppo_coopt", 101.0)
    study.report(tmp_path / "report.md", "# demo\n\n")
    assert "budget pilot" not in (tmp_path / "report.md").read_text()  # none of the pilot's runs is collected yet
    _collected(study, "demo-pilot", "ppo", 100.0)
    _collected(study, "demo-pilot", "ppo_coopt", 108.0)
    study.report(tmp_path / "report.md", "# demo\n\n")
    text = (tmp_path / "report.md").read_text()
    main, pilot = text.split(f"## The budget pilot (9k steps; `{tmp_path / 'results' / 'demo-pilot'}`)")
    assert "| 1 / 1 | 100.0 | 101.0 | 1.0 |" in main and "| 1 / 1 | 100.0 | 108.0 | 8.0 |" in pilot
    assert "### Table 1" in main and "### Table" not in pilot  # the paper's tables: the study's budget only


def _model_zip(path: Path, steps: int) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(path, "w") as archive:  # what SB3's save holds of the step counter
        archive.writestr("data", json.dumps({"num_timesteps": steps}))


def test_keep_lists_each_runs_files_and_only_an_unfinished_runs_latest_checkpoint(tmp_path):
    study = _study(tmp_path)
    pilot, first = [run for _, run in study.planned()][:2]
    paths = {}
    for run, trained in ((pilot, 200), (first, study.spec(*first).timesteps)):  # the pilot unfinished, first done
        folder = _started(study, run)
        (folder / "run.lock").touch()
        (folder / "config.yml").write_text("{}")
        (folder / "tb").mkdir()
        zoo = folder / "zoo" / "ppo" / "humanaware-FeedingSawyer-v0_1"
        for steps in (100, 200):
            checkpoint = zoo / "checkpoints" / str(steps)
            _model_zip(checkpoint / "model.zip", steps)
            (checkpoint / "checkpoint.json").write_text(json.dumps({"steps": steps, "files": ["model.zip"]}))
        (zoo / "0.monitor.csv").write_text("")
        if trained == study.spec(*run).timesteps:
            _model_zip(zoo / "humanaware-FeedingSawyer-v0.zip", trained)
        paths[run] = folder
    kept = set(study.kept_paths())  # the study's runs and its pilot's
    zoo = "zoo/ppo/humanaware-FeedingSawyer-v0_1"
    assert kept == {*(paths[pilot] / name for name in ("config.yml", "run.json", "tb", f"{zoo}/0.monitor.csv",
                                                        f"{zoo}/checkpoints/200")),
                    *(paths[first] / name for name in ("config.yml", "run.json", "tb", f"{zoo}/0.monitor.csv",
                                                        f"{zoo}/humanaware-FeedingSawyer-v0.zip"))}
    assert set(study.kept_paths(study.runs_root / "demo-pilot")) == {p for p in kept if p.is_relative_to(paths[pilot])}


def _episodes(folder: Path, starts: dict[int, list[tuple[int, float, float]]]) -> None:
    """An episodes.csv with one block per start: (timesteps, human_reward, task_reward) per episode."""
    text = "".join(f'#{{"start_timesteps": {start}}}\ntimesteps,human_reward,task_reward,success\n'
                   + "".join(f"{t},{h},{task},1.0\n" for t, h, task in rows) for start, rows in starts.items())
    path = folder / "tb" / "humanaware-FeedingSawyer-v0" / "PPO_1" / "episodes.csv"
    path.parent.mkdir(parents=True)
    path.write_text(text)


def test_curves_put_each_arms_training_episodes_side_by_side_per_bin(tmp_path, capsys):
    study = _study(tmp_path)
    _episodes(_started(study, Run("ppo", ENV, "setting1", 0)),
              {0: [(400, 1.0, 2.0), (1000, 3.0, 4.0), (1500, 9.0, 9.0)],  # 1500: after the resumed checkpoint
               1000: [(1400, 5.0, 6.0), (2100, 7.0, 8.0)]})
    _episodes(_started(study, Run("ours", ENV, "setting1", 0)), {0: [(900, 2.0, 1.0)]})
    table = study.curves(ENV, "setting1", 0, ["human_reward", "task_reward"], bin_steps=1000).splitlines()
    assert table[0] == ("| steps (episodes: ppo / ours) | ppo human_reward | ours human_reward | ppo task_reward "
                        "| ours task_reward |")
    assert table[2:] == ["| 0–1k (2 / 1) | 2.0 | 2.0 | 3.0 | 1.0 |",  # the discarded episode at 1500 dropped
                         "| 1–2k (1 / 0) | 5.0 | – | 6.0 | – |", "| 2–2k (1 / 0) | 7.0 | – | 8.0 | – |"]
    with pytest.raises(ValueError, match="unknown metrics \\['reward'\\]; allowed: .*human_reward"):
        study.curves(ENV, "setting1", 0, ["reward"])
    with pytest.raises(FileNotFoundError, match="no run of demo on .*seed 1 has started"):
        study.curves(ENV, "setting1", 1, ["human_reward"])
    assert study.main(["curves", "--setting", "setting1", "--seed", "0", "--bin", "1000"]) is None
    assert capsys.readouterr().out.splitlines()[2] == "| 0–1k (2 / 1) | 2.0 | 2.0 | 3.0 | 1.0 |"


def test_the_command_line_prints_the_plan_and_the_next_commands(tmp_path, capsys):
    study = _study(tmp_path)
    study.main(["plan"])
    out = capsys.readouterr().out
    assert 'ours: --algo humanaware_ppo --params {"n_envs": 1, "n_steps": 1000, "utility": false}' in out
    assert "stage main: 4 runs" in out
    study.main(["next", "--count", "1"])
    assert capsys.readouterr().out.strip().endswith("run ppo --setting setting1 --seed 0 --budget 9000")
    with pytest.raises(SystemExit):
        study.main(["run", "td3", "--setting", "setting1", "--seed", "0"])
    assert "invalid choice: 'td3'" in capsys.readouterr().err


def _fake_run_command(study: Study, marker: Path, seconds: float, trace: Path | None = None):
    """A stand-in for ``STUDY.py run ...``: it takes the run's lock, waits, and then collects a summary (done),
    or on SIGTERM writes ``marker`` and ends with 143, as a checkpointing run does. With ``trace``, it appends
    "+" to that file once it holds the lock and "-" before it lets go."""
    def command(run: Run) -> list[str]:
        spec = study.spec(*run)
        folder = spec.folder(study.runs_root / study.study_of(spec))
        done = study.results_root / study.study_of(spec) / spec.label / "humanaware-FeedingSawyer-v0" / spec.setting \
            / f"seed{spec.seed}"
        code = f"""
import pathlib, signal, sys, time
signal.signal(signal.SIGTERM, lambda *_: (pathlib.Path({str(marker)!r}).open("a").write("{run.arm}{run.seed} "), sys.exit(143)))
from sb3_humanaware.experiments.locks import run_lock
trace = {str(trace) if trace else None!r}
with run_lock(pathlib.Path({str(folder)!r})):
    trace and pathlib.Path(trace).open("a").write("+")
    time.sleep({seconds})
    trace and pathlib.Path(trace).open("a").write("-")
    pathlib.Path({str(done)!r}).mkdir(parents=True, exist_ok=True)
    pathlib.Path({str(done)!r}, "summary.json").write_text("{{}}")
"""
        return [sys.executable, "-c", code]
    return command


def test_work_keeps_the_slots_busy_until_the_plan_is_done(tmp_path, capsys):
    study = _study(tmp_path)
    assert study.work(2, _fake_run_command(study, tmp_path / "stopped", 0.2), tmp_path / "logs", poll_s=0.05) == 0
    assert {study.state(run) for _, run in study.planned()} == {"done"}
    assert capsys.readouterr().out.count("demo work: started") == 5
    assert len(list((tmp_path / "logs").glob("*.log"))) == 5


def test_a_run_that_another_process_trains_takes_a_slot(tmp_path, capsys):
    study = _study(tmp_path)
    last = [run for _, run in study.planned()][-1]
    spec = study.spec(*last)
    trace = tmp_path / "trace"
    with run_lock(spec.folder(study.runs_root / study.study_of(spec))):  # "another process" trains the last run
        assert study.work(2, _fake_run_command(study, tmp_path / "stopped", 0.3, trace), tmp_path / "logs",
                          poll_s=0.05) == 0
    assert trace.read_text() == "+-" * 4  # the other four runs, one at a time through the one slot left
    assert study.state(last) == "to start"  # not started by work: it was trained elsewhere
    out = capsys.readouterr().out
    assert "demo work: 1 of the plan's runs train in other processes and take a slot each" in out
    assert out.count("demo work: started") == 4


def test_a_start_waits_out_a_test_of_its_lock_and_refuses_a_live_holder(tmp_path, monkeypatch):
    folder = tmp_path / "run"
    folder.mkdir()
    (folder / "run.lock").touch()
    testing = threading.Event()

    def test_the_lock_again_and_again() -> None:
        while not testing.is_set():
            held(folder)

    tester = threading.Thread(target=test_the_lock_again_and_again, daemon=True)
    tester.start()
    try:
        for _ in range(200):  # each start may meet a test's shared lock: it waits for it, it is not refused
            with run_lock(folder):
                pass
    finally:
        testing.set()
        tester.join()
    monkeypatch.setattr(locks, "LOCK_WAIT_S", 0.1)
    with run_lock(folder), pytest.raises(locks.RunInUse, match=f"is being trained by pid {os.getpid()} on "):
        with run_lock(folder):
            pass


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_work_sends_its_runs_one_sigterm_on_a_signal_and_returns_its_code(tmp_path, signum):
    study = _study(tmp_path)  # (the stand-in runs checkpoint on SIGTERM only: a SIGINT would end them unsaved)

    returned = threading.Event()

    def stop_once_both_train() -> None:
        deadline = time.monotonic() + 120  # (should the children never start, the assertions below say so)
        while sum(study.state(run).startswith("training") for _, run in study.planned()) < 2:
            if returned.is_set() or time.monotonic() > deadline:
                return
            time.sleep(0.05)
        os.kill(os.getpid(), signum)

    threading.Thread(target=stop_once_both_train, daemon=True).start()
    before = signal.getsignal(signum)
    try:
        code = study.work(2, _fake_run_command(study, tmp_path / "stopped", 30), tmp_path / "logs", poll_s=0.05)
    finally:
        returned.set()
    assert code == 128 + signum
    assert sorted((tmp_path / "stopped").read_text().split()) == ["ppo0", "ppo0"]  # the pilot's and the main one
    assert {study.state(run) for _, run in study.planned()} == {"to start"}  # stopped before any was done
    assert signal.getsignal(signum) == before  # this process's own handler is back


def test_work_stops_its_runs_when_its_hours_are_up(tmp_path):
    study = _study(tmp_path)
    code = study.work(2, _fake_run_command(study, tmp_path / "stopped", 30), tmp_path / "logs", poll_s=0.05,
                      hours=4 / 3600)
    assert code == 143  # as a SIGTERM stops it; each run checkpointed (here: wrote its marker) and ended
    assert sorted((tmp_path / "stopped").read_text().split()) == ["ppo0", "ppo0"]
    with pytest.raises(ValueError, match="hours must be > 0"):
        study.work(1, _fake_run_command(study, tmp_path / "stopped", 0), tmp_path / "logs", hours=0)
