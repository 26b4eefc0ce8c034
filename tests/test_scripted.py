"""The tasks are solvable by scripted IK robots; their episodes are seeded-deterministic; the fidelity gate."""
from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from humanaware_envs.registration import EPISODE_STEPS
from humanaware_envs.scripted import run_episode, scripted_robot


@pytest.mark.parametrize("robot", ["Sawyer", "Jaco"])
def test_scripted_robot_succeeds_at_feeding_for_most_seeds(robot):
    env = gym.make(f"humanaware/Feeding{robot}-v0", impairment="none")
    results = [run_episode(env, seed=s) for s in range(6)]
    env.close()
    successes = sum(r["success"] for r in results)
    assert successes >= 4, [r["progress"] for r in results]


def _scripted_trace(env, seed: int, steps: int = EPISODE_STEPS) -> np.ndarray:
    """Observations, rewards and progress of the first ``steps`` of a scripted episode (no early end)."""
    base = env.unwrapped
    obs, _ = base.reset(seed=seed)
    robot = scripted_robot(base)
    rows = []
    for _ in range(steps):
        obs, reward, _, _, info = base.step(robot())
        rows.append(np.concatenate([obs["robot"], obs["human"], [reward, info["human_reward"], info["task_progress"]]]))
    return np.array(rows)


POUR_STEPS = 140  # seed 2's lip pour is over by then (its water is out by step 125, its cup at 110° by 130)


def _pour(history: int | None) -> tuple[np.ndarray, int, int]:
    """Sawyer's scripted pour of seed 2 (its first ``POUR_STEPS``) on an env that first ran 20 steps of seeded
    random actions (or none).

    Returns the trace, the particles that reached the mouth and those spilled. Sawyer: the lip pour delivers
    there (on DrinkingJaco it mostly does not reach the mouth, see docs/environments.md).
    """
    env = gym.make("humanaware/DrinkingSawyer-v0", impairment="none", terminate_on_success=False)
    if history is not None:
        env.reset(seed=5)
        env.action_space.seed(history)
        for _ in range(20):  # some history: water moving in the cup
            env.step(env.action_space.sample())
    trace = _scripted_trace(env, 2, POUR_STEPS)
    particles = env.unwrapped.particles
    in_mouth, spilled = particles.in_mouth, int(particles.count - particles.in_mouth - particles.live.sum())
    env.close()
    return trace, in_mouth, spilled


def test_drinking_pour_is_seeded_and_its_outcome_history_free():
    """The scripted pour repeats exactly after the same history; after another, its outcome is the same.

    Exactly equal only for the same history: PyBullet's broadphase drops stale contact pairs a tenth per pass
    from a rotating index that no API resets, so the contact order (and the pour's last bits) can depend on
    earlier episodes (docs/environments.md). History 3 is one that changes the contact order.
    """
    fresh, fresh_mouth, fresh_spilled = _pour(None)
    a, a_mouth, a_spilled = _pour(3)
    b, b_mouth, b_spilled = _pour(3)
    np.testing.assert_array_equal(a, b)
    assert (a_mouth, a_spilled) == (b_mouth, b_spilled)
    # seed 2 puts most of the water in the mouth and spills some, whatever came before
    assert (a_mouth, a_spilled) == (fresh_mouth, fresh_spilled) and fresh_mouth > 0 and fresh_spilled > 0
    np.testing.assert_allclose(a[:, -2].sum(), fresh[:, -2].sum(), atol=0.05)  # the person's return
    np.testing.assert_allclose(a[:, -1], fresh[:, -1], atol=0.02)  # the task's progress, step by step


def test_scripted_wiper_clears_targets():
    env = gym.make("humanaware/BedBathingSawyer-v0", impairment="none")
    totals = run_episode(env, seed=0)
    env.close()
    assert totals["progress"] > 0


def test_fidelity_gate_rule(monkeypatch):
    """|Δ| must stay within 2 s.e.m. of the paired differences and within 5 % of the baseline mean."""
    spec = importlib.util.spec_from_file_location("fidelity", Path(__file__).parents[1] / "benchmarks" / "fidelity.py")
    fidelity = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, "fidelity", fidelity)  # dataclasses look their module up
    spec.loader.exec_module(fidelity)
    base = np.array([100.0, 102.0, 98.0, 101.0])
    assert fidelity.gate(base, base)[2]  # identical
    assert fidelity.gate(base, base + np.array([1.0, -1.0, 0.5, -0.5]))[2]  # noise, under 5 %
    assert not fidelity.gate(base, base + np.array([3.0, 2.9, 3.1, 3.0]))[2]  # consistent shift: > 2 s.e.m.
    assert not fidelity.gate(base, base + np.array([40.0, -20.0, 30.0, -10.0]))[2]  # within noise, but > 5 %


def _scripted_episode(env, seed: int) -> tuple[int, int | None, bool, bool, dict]:
    """Steps taken, the first step with success, and the last step's flags and info."""
    from humanaware_envs.scripted import ScriptedFeeder

    env.reset(seed=seed)
    feeder, steps, first_success = ScriptedFeeder(env.unwrapped), 0, None
    while True:
        _, _, terminated, truncated, info = env.step(feeder())
        steps += 1
        if info["success"] and first_success is None:
            first_success = steps
        if terminated or truncated:
            return steps, first_success, terminated, truncated, info


def test_success_ends_the_episode_as_the_paper_does():
    """Default protocol: the scripted feeder's success is ``terminated`` at that very step, not a timeout."""
    env = gym.make("humanaware/FeedingSawyer-v0", impairment="none")
    steps, first_success, terminated, truncated, info = _scripted_episode(env, seed=1)
    env.close()
    assert terminated and not truncated and info["success"]
    assert steps == first_success < 200


def test_terminate_on_success_false_runs_to_the_time_limit():
    """The same seed without termination: success comes at the same step, the episode runs on to 200 steps."""
    ending = gym.make("humanaware/FeedingSawyer-v0", impairment="none")
    running = gym.make("humanaware/FeedingSawyer-v0", impairment="none", terminate_on_success=False)
    short, long = _scripted_episode(ending, seed=1), _scripted_episode(running, seed=1)
    ending.close()
    running.close()
    assert long[0] == 200 and long[3] and not long[2]
    assert long[1] == short[1] == short[0]


def test_terminate_on_success_must_be_a_bool():
    with pytest.raises(ValueError, match="terminate_on_success must be True or False"):
        gym.make("humanaware/FeedingSawyer-v0", terminate_on_success="yes")


def _benchmark(name: str, monkeypatch: pytest.MonkeyPatch):
    """The module ``benchmarks/<name>.py``, imported as its scripts run (``benchmarks/`` on the path)."""
    monkeypatch.syspath_prepend(str(Path(__file__).parents[1] / "benchmarks"))
    return importlib.import_module(name)


def test_the_committed_lip_pours_give_the_fidelity_table_in_the_docs(capsys, monkeypatch):
    """docs/benchmarks.md, "Lip pour, 30 seeds": recomputed from the episodes in results/drinking_fidelity/."""
    root = Path(__file__).parents[1]
    fidelity = _benchmark("drinking_fidelity", monkeypatch)
    fidelity.summarize(sorted(str(p) for p in (root / "results" / "drinking_fidelity").glob("*.jsonl")))
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    summaries = {line["group"]: line for line in lines if "group" in line}
    ours, no_nose, cone, reference, controllable = (summaries[g] for g in (
        "ours faithful", "ours no_nose", "ours cone", "reference AG 1.0", "reference AG 1.0, person controllable"))
    assert {group["seeds"] for group in (ours, no_nose, cone, reference, controllable)} == {"0-29 (30)"}
    assert (controllable["delivered_share"][0], controllable["successes"]) == (0.84, "25 of 30")
    assert (ours["delivered_share"][0], ours["successes"]) == (0.906, "24 of 30")
    assert (no_nose["delivered_share"][0], no_nose["successes"]) == (0.915, "25 of 30")
    assert (cone["delivered_share"][0], cone["successes"]) == (0.968, "29 of 30")
    assert (reference["delivered_share"][0], reference["successes"]) == (0.77, "23 of 30")
    differences = {(line["delivered of"], line["minus"]): (line["difference"], line["welch_95"])
                   for line in lines if "difference" in line}
    assert differences[("ours faithful", "reference AG 1.0")] == (8.7, 8.21)
    assert differences[("ours faithful", "reference AG 1.0, person controllable")] == (4.23, 6.48)
    assert differences[("ours no_nose", "reference AG 1.0")] == (9.27, 8.09)
    assert differences[("ours cone", "reference AG 1.0")] == (12.67, 7.21)
    docs = (root / "docs" / "benchmarks.md").read_text()
    assert "| ours, faithful (today's cup and the face with its nose) | 58.0 ± 2.2 (91 %) | 5.9 ± 2.2 | 24 of 30 |" in docs
    assert "| ours, today's cup, the face without the nose (`--variant no_nose`) | 58.6 ± 2.1 (92 %) | 5.3 ± 2.1 | 25 of 30 |" in docs
    assert "| ours, the former cone (`--variant cone`) | 62.0 ± 0.9 (97 %) | 2.0 ± 0.9 | 29 of 30 |" in docs
    assert "+4.2 ± 6.5 particles of 64" in docs and "ours delivers +8.7 ± 8.2" in docs
    assert "| reference (AG 1.0), person controllable (`DrinkingSawyerHumanEnv`, as ours) | 53.8 ± 2.5 (84 %) |" in docs


def test_the_committed_tilt_probes_give_the_outflow_table_in_the_docs(capsys, monkeypatch):
    """docs/benchmarks.md, "How the water leaves the cup": recomputed from the probes in results/cup_outflow/."""
    root = Path(__file__).parents[1]
    cup_outflow = _benchmark("cup_outflow", monkeypatch)
    cup_outflow.summarize(sorted(str(p) for p in (root / "results" / "cup_outflow").glob("*.jsonl")))
    rows = {row["group"]: row for row in map(json.loads, capsys.readouterr().out.splitlines())}
    docs = (root / "docs" / "benchmarks.md").read_text()
    for group, label in (("reference AG 1.0", "reference (AG 1.0)"), ("ours faithful", "ours, faithful"),
                         ("ours cone", "ours, the former cone")):
        row = rows[f"{group} 1.0°/step"]
        cells = [f"{row[key][0]:.1f} ± {row[key][1]:.1f}" for key in ("tilt_10pc_out", "tilt_50pc_out",
                                                                        "tilt_90pc_out", "left_at_90", "left_at_95")]
        assert f"| {label} | {row['seeds']} | " + " | ".join(cells) + " |" in docs, (label, cells)


def test_the_committed_face_profiles_give_the_table_in_the_docs():
    """docs/benchmarks.md, "its face has a nose": the mid-plane rows, from results/face_profile/."""
    root = Path(__file__).parents[1]
    docs = (root / "docs" / "benchmarks.md").read_text()
    for sim, label in (("reference", "reference (AG 1.0)"), ("ours", "ours"),
                       ("ours_no_nose", "ours without the nose (until 2026-12-21)")):
        for row in map(json.loads, (root / "results" / "face_profile" / f"{sim}.jsonl").read_text().splitlines()):
            surface = dict(zip(row["dz_m"], row["face_y_minus_mouth_cm"]["+0.00"]))
            cells = [f"{surface[dz]:+.1f}".replace("-", "−") for dz in (-0.02, -0.01, 0.0, 0.01, 0.02, 0.03, 0.04, 0.05)]
            assert f"| {label}, {row['gender']} | " + " | ".join(cells) + " |" in docs, (sim, row["gender"])


def test_drinkings_face_in_front_of_the_mouth_is_the_references(monkeypatch):
    """Drinking's face in the person's mid-plane, from 2 cm below the mouth target to 4 cm above it (the nose),
    within 0.4 cm of the reference's head mesh (results/face_profile/reference.jsonl); the face without its
    nose (its committed profile) is not."""
    face_profile = _benchmark("face_profile", monkeypatch)
    folder = Path(__file__).parents[1] / "results" / "face_profile"
    reference, no_nose = ({row["gender"]: np.asarray(row["face_y_minus_mouth_cm"]["+0.00"])
                           for row in map(json.loads, (folder / name).read_text().splitlines())}
                          for name in ("reference.jsonl", "ours_no_nose.jsonl"))
    heights = [k for k, dz in enumerate(face_profile.DZ) if -0.02 <= dz <= 0.04]
    for gender in face_profile.SEEDS:
        env, client, body, mouth = face_profile.ours_face(gender)
        ours = np.asarray(face_profile.profile(client, body, mouth)["+0.00"])
        env.close()
        assert np.abs(ours - reference[gender])[heights].max() <= 0.4, (gender, ours, reference[gender])
        assert np.abs(no_nose[gender] - reference[gender])[heights].max() > 0.4, gender


def _leaning_cup(heading_deg: float, tilt_deg: float) -> tuple[float, ...]:
    """An upright cup's orientation tilted ``tilt_deg``, its top leaning towards the world heading ``heading_deg``
    (0: +y, the person's side; 90: +x)."""
    import pybullet as p

    heading = np.deg2rad(heading_deg)
    lean_axis = np.cross([np.sin(heading), np.cos(heading), 0.0], [0.0, 0.0, -1.0])
    return p.getQuaternionFromAxisAngle(lean_axis.tolist(), np.deg2rad(tilt_deg))


@pytest.mark.parametrize("wobble_deg", [0.0, 0.05, 0.5, 2.0])
@pytest.mark.parametrize("wobble_towards_deg", [0.0, 90.0, 180.0])
def test_a_nearly_upright_cups_lip_stays_on_the_side_towards_the_person(wobble_deg, wobble_towards_deg):
    """A wobble of a few degrees in any direction must not swing the lip round the rim (it made the lip pour
    aim one rim point at its waypoint while it measured another, and stall: seeds 6, 11, 24 of the 30)."""
    from humanaware_envs.scripted import lowest_rim_point

    rim, towards = (0.1275, 0.044), np.array([0.0, 1.0, 0.0])
    point = lowest_rim_point(_leaning_cup(wobble_towards_deg, wobble_deg), rim, towards)
    assert point[2] == pytest.approx(rim[0]) and np.hypot(*point[:2]) == pytest.approx(rim[1])
    assert point[:2] @ towards[:2] / rim[1] > 0.9  # on the person's side (the cup's body frame is the world's here)


@pytest.mark.parametrize("tilt_deg", [10.0, 45.0, 90.0])
def test_a_tilted_cups_lip_is_its_rims_lowest_point(tilt_deg):
    """Tilted towards the person, the lowest point itself; tilted another way, at most the blend's angle
    (``atan(sin LEVEL_TILT / sin tilt)``) round the rim from it."""
    import pybullet as p
    from humanaware_envs.scripted import LEVEL_TILT, lowest_rim_point

    rim = (0.1275, 0.044)
    angles = np.linspace(0.0, 2 * np.pi, 3600, endpoint=False)
    circle = np.stack([rim[1] * np.cos(angles), rim[1] * np.sin(angles), np.full_like(angles, rim[0])], axis=1)
    for heading, bound in ((0.0, 0.2), (90.0, None), (200.0, None)):  # 0: towards the person
        orientation = _leaning_cup(heading, tilt_deg)
        rotation = np.array(p.getMatrixFromQuaternion(orientation)).reshape(3, 3)
        lowest = circle[np.argmin((circle @ rotation.T)[:, 2])]
        point = lowest_rim_point(orientation, rim, np.array([0.0, 1.0, 0.0]))
        apart = np.rad2deg(np.arccos(np.clip(point[:2] @ lowest[:2] / rim[1] ** 2, -1.0, 1.0)))
        blend = np.rad2deg(np.arctan(np.sin(LEVEL_TILT) / np.sin(np.deg2rad(tilt_deg))))
        assert apart <= (bound if bound is not None else blend + 0.2), (heading, apart, blend)


def test_the_lip_pour_reaches_its_waypoint_where_a_wobble_stalled_it():
    """DrinkingSawyer seed 6 (docs/benchmarks.md, "Lip pour, 30 seeds"): the arm stopped 6 cm from its waypoint,
    aiming one rim point at it while measuring another, and never poured."""
    from humanaware_envs.scripted import ScriptedDrinker

    env = gym.make("humanaware/DrinkingSawyer-v0", impairment="none", terminate_on_success=False)
    env.reset(seed=6)
    drinker = ScriptedDrinker(env.unwrapped)
    for _ in range(60):
        env.step(drinker())
    assert drinker.pour.phase == "pour"
    env.close()
