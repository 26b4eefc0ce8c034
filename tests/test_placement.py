"""Robot base placement: Assistive Gym's search chains its IK goals, and its starts are solvable."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pybullet as p
import pytest
from humanaware_envs import placement
from humanaware_envs.scripted import run_episode


def _count_candidates(env, monkeypatch) -> list[np.ndarray]:
    """Record each base position the search tries."""
    tried = []
    real = env.robot.set_base_pose

    def spy(pos, orn):
        tried.append(np.asarray(pos, float).copy())
        return real(pos, orn)

    monkeypatch.setattr(env.robot, "set_base_pose", spy)
    return tried


@pytest.mark.parametrize("robot", ["Sawyer", "PR2"])
def test_search_chains_each_candidates_ik_from_the_home_pose(robot, monkeypatch):
    """Per candidate, the first IK starts at the home pose (zeros, or the tuck) and each later goal
    starts where the previous solve left the arm, as ``position_robot_toc`` does: so the start
    configuration is one from which the mouth was reached, not one from an unrelated IK branch."""
    env = gym.make(f"humanaware/Feeding{robot}-v0", placement="search").unwrapped
    env.reset(seed=0)
    robot_body, starts, solutions = env.robot, [], []
    real_ik = robot_body.ik

    def spy(pos, orn=None, rest=None, **kwargs):
        starts.append(robot_body.arm_angles())
        solutions.append(real_ik(pos, orn, rest=rest, **kwargs))
        return solutions[-1]

    monkeypatch.setattr(robot_body, "ik", spy)
    tried = _count_candidates(env, monkeypatch)
    placement.search_placement(env, np.random.default_rng(0), candidates=4)
    env.close()
    home = placement.home_angles(env)
    first_of_candidate = [i for i, q in enumerate(starts) if np.allclose(q, home, atol=1e-9)]
    assert first_of_candidate[0] == 0 and len(first_of_candidate) == len(tried) >= 4, "each candidate starts at home"
    chained = [i for i in range(1, len(starts)) if i not in first_of_candidate]
    assert chained, "Feeding has more than one goal per candidate"
    for i in chained:
        np.testing.assert_allclose(starts[i], solutions[i - 1], atol=1e-6)


@pytest.mark.parametrize("mode", ["pool", "search"])
def test_scripted_feeder_solves_every_start(mode):
    """With the chained search (live, or the pool built from it), the scripted feeder, which only
    steps locally in joint space, succeeds on each of these starts (the pool before the chaining
    failed 2007 and 2011 of them: its arm starts needed a reconfiguration)."""
    env = gym.make("humanaware/FeedingSawyer-v0", preference="setting1", placement=mode)
    results = {seed: run_episode(env, seed=seed)["success"] for seed in range(2000, 2012)}
    env.close()
    assert all(results.values()), results


def test_search_goes_on_sampling_until_a_candidate_is_valid(monkeypatch):
    """As ``position_robot_toc`` (``while iteration < attempts or best_position is None``): with the
    first 6 collision checks failing, a 4-candidate search goes on until one passes, and keeps that one."""
    env = gym.make("humanaware/FeedingSawyer-v0", placement="search").unwrapped
    env.reset(seed=0)
    tried = _count_candidates(env, monkeypatch)
    checks = []
    real_check = placement._in_collision

    def fails_six_times(e) -> bool:
        checks.append(e)
        return len(checks) <= 6 or real_check(e)

    monkeypatch.setattr(placement, "_in_collision", fails_six_times)
    result = placement.search_placement(env, np.random.default_rng(0), candidates=4)
    env.close()
    assert len(checks) >= 7 and len(tried) > 4
    np.testing.assert_allclose(result.base_position, tried[-1])


def test_search_without_a_valid_candidate_warns_and_keeps_the_first(monkeypatch):
    env = gym.make("humanaware/FeedingSawyer-v0", placement="search").unwrapped
    env.reset(seed=0)
    tried = _count_candidates(env, monkeypatch)
    monkeypatch.setattr(placement, "_in_collision", lambda e: True)
    with pytest.warns(RuntimeWarning, match="no valid base placement for feeding .* in 12 candidates"):
        result = placement.search_placement(env, np.random.default_rng(0), candidates=3, max_candidates=12)
    env.close()
    assert len(tried) == 12
    np.testing.assert_allclose(result.base_position, tried[0])


def test_the_starts_fingerprint_covers_one_task_and_robot_and_nothing_else(monkeypatch):
    """A run records its env's rows' fingerprint: it changes with those rows (either gender) and not with another
    env's, and it tells rows from a gender searched live."""
    rows = np.arange(24, dtype=np.float64).reshape(2, 12)
    pool = {placement.pool_key("drinking", "sawyer", g): rows + i for i, g in enumerate(("male", "female"))}
    pool[placement.pool_key("feeding", "baxter", "male")] = rows
    monkeypatch.setattr(placement, "_load_pool", lambda: dict(pool))
    before = placement.starts_digest("drinking", "sawyer")
    assert len(before) == 16 and before != placement.starts_digest("feeding", "baxter")
    pool[placement.pool_key("feeding", "baxter", "male")] = rows + 1.0  # a rebuild of another env's rows
    assert placement.starts_digest("drinking", "sawyer") == before
    pool[placement.pool_key("drinking", "sawyer", "female")] = rows + 1.0 + 1e-12  # one row moved a little
    assert placement.starts_digest("drinking", "sawyer") != before
    pool[placement.pool_key("drinking", "sawyer", "female")] = rows[:0]  # no rows: that gender is searched live
    live = placement.starts_digest("drinking", "sawyer")
    del pool[placement.pool_key("drinking", "sawyer", "female")]
    assert placement.starts_digest("drinking", "sawyer") == live != before


def test_a_rebuild_reports_the_rows_it_changed():
    rows = np.zeros((4, 12))
    moved = rows.copy()
    moved[2, 5] = 0.1
    old = {"a": rows, "b": rows, "c": rows}
    changed = placement.changed_rows(old, {"a": rows.copy(), "b": moved, "c": rows[:3], "d": rows})
    assert {key: indices.tolist() for key, indices in changed.items()} == {"a": [], "b": [2], "c": [0, 1, 2], "d": [0, 1, 2, 3]}


def test_the_rebuild_benchmark_draws_its_starts_from_the_rows_it_is_given(monkeypatch):
    """benchmarks/pool_rebuild.py compares old and new rows on the same seeds: its envs must start from them."""
    import importlib.util
    import sys
    from pathlib import Path

    path = Path(__file__).parents[1] / "benchmarks" / "pool_rebuild.py"
    spec = importlib.util.spec_from_file_location("pool_rebuild", path)
    module = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, "pool_rebuild", module)
    monkeypatch.syspath_prepend(str(path.parent))
    spec.loader.exec_module(module)
    rows = placement.load_pool(placement.POOL_FILE)[placement.pool_key("feeding", "sawyer", "male")][[5, 9]]
    env = gym.make("humanaware/FeedingSawyer-v0", gender="male").unwrapped
    module._draw_from(rows)(env)
    drawn = set()
    for seed in range(6):
        env.reset(seed=seed)
        base = p.getBasePositionAndOrientation(env.robot.body, physicsClientId=env.client)[0]
        matches = [i for i, row in enumerate(rows) if np.allclose(base, row[:3], atol=1e-6)]
        assert len(matches) == 1, f"seed {seed}: the base {base} is none of the given rows"
        drawn.add(matches[0])
    env.close()
    assert drawn == {0, 1}
