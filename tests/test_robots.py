"""Robot bodies: generated URDFs, limits, kinematics and the slow position-control motion."""
from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest
from humanaware_envs.bodies.robot import Robot
from humanaware_envs.bodies.robot_specs import BAXTER_ARM, ROBOTS, UNBOUNDED, robot_spec
from humanaware_envs.bodies.urdf import (
    Joint,
    Link,
    box,
    capsule,
    cylinder,
    link_inertial,
    rpy_matrix,
    segment,
    sphere,
    split_moving_compounds,
    write_urdf,
)

TIME_STEP = 0.02
GAIN, FORCE = 0.025, 1.0  # Feeding's arm motor settings
TASK_OF_SIDE = {"right": "feeding", "left": "bed_bathing"}

_SAWYER = [(-3.050, 3.050), (-3.818, 2.282), (-3.051, 3.051), (-3.051, 3.051), (-2.984, 2.984), (-2.984, 2.984),
           (-4.710, 4.710)]
_BAXTER = [(-1.702, 1.702), (-2.147, 1.047), (-3.054, 3.054), (-0.05, 2.618), (-3.059, 3.059), (-1.571, 2.094),
           (-3.059, 3.059)]
_JACO = [(-6.283, 6.283), (0.820, 5.463), (-6.283, 6.283), (0.524, 5.760), (-6.283, 6.283), (1.134, 5.149),
         (-6.283, 6.283)]
_PR2_RIGHT = [(-2.285, 0.715), (-0.524, 1.396), (-3.9, 0.8), (-2.321, 0.0), (-UNBOUNDED, UNBOUNDED), (-2.18, 0.0),
              (-UNBOUNDED, UNBOUNDED)]
_PR2_LEFT = [(-0.715, 2.285), _PR2_RIGHT[1], (-0.8, 3.9)] + _PR2_RIGHT[3:]
# Action-clamp limits measured in the reference simulator (assistive-envs.md 1.4).
REFERENCE_LIMITS = {
    ("sawyer", "right"): _SAWYER, ("sawyer", "left"): _SAWYER,
    ("baxter", "right"): _BAXTER, ("baxter", "left"): _BAXTER,
    ("jaco", "right"): _JACO, ("jaco", "left"): _JACO,
    ("pr2", "right"): _PR2_RIGHT, ("pr2", "left"): _PR2_LEFT,
}


def _connect() -> int:
    c = p.connect(p.DIRECT)
    p.setGravity(0, 0, 0, physicsClientId=c)
    p.setTimeStep(TIME_STEP, physicsClientId=c)
    return c


@pytest.fixture
def make_robot():
    """Robots, each in its own client (PyBullet reuses removed body ids with stale Jacobian caches)."""
    clients = []

    def make(name: str, side: str = "right") -> Robot:
        clients.append(_connect())
        robot = Robot(clients[-1], name, TASK_OF_SIDE[side])
        robot.prepare()
        return robot

    yield make
    for c in clients:
        p.disconnect(c)


def _mid(robot: Robot) -> np.ndarray:
    return (np.maximum(robot.lower, -np.pi) + np.minimum(robot.upper, np.pi)) / 2


def _random_q(robot: Robot, rng: np.random.Generator) -> np.ndarray:
    return rng.uniform(np.maximum(robot.lower, -np.pi), np.minimum(robot.upper, np.pi))


def _command(robot: Robot, target: np.ndarray) -> None:
    n = len(robot.arm_joints)
    p.setJointMotorControlArray(robot.body, robot.arm_joints.tolist(), p.POSITION_CONTROL,
                                targetPositions=target.tolist(), positionGains=[GAIN] * n, forces=[FORCE] * n,
                                physicsClientId=robot.client)


def _steps(robot: Robot, n: int) -> None:
    for _ in range(n):
        p.stepSimulation(physicsClientId=robot.client)


def _rotation_vector(q_from, q_to) -> np.ndarray:
    """World-frame rotation vector taking orientation ``q_from`` to ``q_to``."""
    _, inverse = p.invertTransform((0, 0, 0), q_from)
    _, d = p.multiplyTransforms((0, 0, 0), q_to, (0, 0, 0), inverse)
    d = np.asarray(d) * (1 if d[3] >= 0 else -1)
    norm = np.linalg.norm(d[:3])
    return d[:3] / norm * 2 * math.atan2(norm, d[3]) if norm > 1e-12 else np.zeros(3)


# ---------------------------------------------------------------------------------- URDF
def test_inertia_of_primitives():
    mass, com, tensor = link_inertial(Link("b", 2.0, (box(0.1, 0.2, 0.3, (0, 0, 1)),)))
    assert mass == 2.0 and np.allclose(com, (0, 0, 1))
    assert np.allclose(np.diag(tensor), [2 / 12 * 0.13, 2 / 12 * 0.10, 2 / 12 * 0.05])
    _, _, lying = link_inertial(Link("c", 1.0, (capsule(0.05, 0.2, rpy=(0, math.pi / 2, 0)),)))
    _, _, upright = link_inertial(Link("c", 1.0, (capsule(0.05, 0.2),)))
    assert np.allclose(np.diag(lying), np.diag(upright)[[2, 1, 0]])
    assert link_inertial(Link("frame"))[0] > 0 and np.all(np.diag(link_inertial(Link("frame"))[2]) > 0)


def test_segment_spans_its_end_points():
    shape = segment((0.1, 0.2, 0.3), (0.1, -0.3, 0.0), 0.04)
    axis = rpy_matrix(shape.rpy)[:, 2] * shape.size[1] / 2
    ends = {tuple(np.round(np.asarray(shape.xyz) + s * axis, 9)) for s in (-1, 1)}
    assert ends == {(0.1, 0.2, 0.3), (0.1, -0.3, 0.0)}


def test_write_urdf_is_cached_by_content():
    xml = '<?xml version="1.0"?>\n<robot name="t"><link name="a"/></robot>\n'
    path = write_urdf("test_cache", xml)
    assert write_urdf("test_cache", xml) == path and path.read_text() == xml
    assert not list(path.parent.glob(".test_cache-*.tmp"))


def test_split_keeps_mass_and_inertia_and_static_compounds():
    shapes = (cylinder(0.06, 0.107, (0, 0, -0.0535)), box(0.1, 0.05, 0.2, (0.02, 0, 0.14), (0.3, 0.2, 0.1)),
              sphere(0.04, (0, 0.05, 0.3)))
    root = Link("root", 0.0, shapes)
    links = [root, Link("arm", 4.0, shapes), Link("hand", 1.0, shapes)]
    joints = [Joint("j", "revolute", "root", "arm", (0, 0, 0.1), lower=-1, upper=1),
              Joint("f", "fixed", "arm", "hand", (0, 0, 0.4), (0.1, 0, 0))]
    new_links, new_joints = split_moving_compounds(links, joints)
    by_name = {link.name: link for link in new_links}
    assert by_name["root"] == root  # static: stays compound
    for name in ("arm", "hand"):  # moving (a fixed joint below a revolute one moves too)
        group = [by_name[name]] + [by_name[f"{name}_part{k}"] for k in (1, 2)]
        assert all(len(link.shapes) == 1 for link in group)
        mass, com, tensor = link_inertial(links[1] if name == "arm" else links[2])
        frames = [(np.eye(3), np.zeros(3))] + [
            (rpy_matrix(j.rpy), np.array(j.xyz)) for j in new_joints if j.parent == name and "_part" in j.child]
        parts = [link_inertial(link) for link in group]
        assert sum(m for m, _, _ in parts) == pytest.approx(mass)
        centres = [r @ c + t for (_, c, _), (r, t) in zip(parts, frames)]
        assert sum(m * c for (m, _, _), c in zip(parts, centres)) / mass == pytest.approx(com)
        total = sum(r @ i @ r.T + m * ((c - com) @ (c - com) * np.eye(3) - np.outer(c - com, c - com))
                    for (m, _, i), (r, _), c in zip(parts, frames, centres))
        assert np.allclose(total, tensor, atol=1e-12)


# -------------------------------------------------------------------------------- robots
@pytest.mark.parametrize("name", list(ROBOTS))
def test_moving_links_have_one_collision_primitive(name):
    """Compound shapes on moving links make PyBullet's contacts depend on earlier episodes."""
    c = _connect()
    try:
        robot = Robot(c, name, "feeding")
        count = p.getNumJoints(robot.body, physicsClientId=c)
        infos = [p.getJointInfo(robot.body, j, physicsClientId=c) for j in range(count)]
        moving: set[int] = set()
        for info in infos:  # parents come before their children
            if info[2] != p.JOINT_FIXED or info[16] in moving:
                moving.add(info[0])
        assert len(moving) > 7
        counts = {j: len(p.getCollisionShapeData(robot.body, j, physicsClientId=c)) for j in moving}
        assert max(counts.values()) <= 1, {infos[j][12].decode(): n for j, n in counts.items() if n > 1}
    finally:
        p.disconnect(c)


@pytest.mark.parametrize("name", ["sawyer", "baxter", "panda"])
def test_pedestal_stands_on_the_floor_at_the_search_height(make_robot, name):
    robot = make_robot(name)
    for task, offset in robot.spec.arms["right"].toc_base_offset.items():
        robot.set_base_pose((0, 0, offset[2]), (0, 0, 0, 1))
        p.performCollisionDetection(physicsClientId=robot.client)  # updates the static base's AABB
        bottom = min(p.getAABB(robot.body, link, physicsClientId=robot.client)[0][2]
                     for link in range(-1, p.getNumJoints(robot.body, physicsClientId=robot.client)))
        assert bottom == pytest.approx(0.0, abs=0.015), task  # convex-hull cylinders have a margin


def test_baxter_upper_elbow_parts_cover_the_table_shapes(make_robot):
    robot = make_robot("baxter")
    row = next(r for r in BAXTER_ARM if r.child == "right_upper_elbow")
    link, part = robot.link("right_upper_elbow"), robot.link("right_upper_elbow_part1")
    pos, orn = robot.link_pose(link)
    expected = np.asarray(pos) + np.array(p.getMatrixFromQuaternion(orn)).reshape(3, 3) @ row.shapes[1].xyz
    assert robot.link_pose(part)[0] == pytest.approx(expected)
    masses = [p.getDynamicsInfo(robot.body, j, physicsClientId=robot.client)[0] for j in (link, part)]
    assert sum(masses) == pytest.approx(row.mass)


@pytest.mark.parametrize("name", list(ROBOTS))
@pytest.mark.parametrize("side", ["right", "left"])
def test_loads_with_seven_arm_joints(make_robot, name, side):
    robot = make_robot(name, side)
    assert robot.side == side and len(set(robot.arm_joints)) == 7
    types = {p.getJointInfo(robot.body, j, physicsClientId=robot.client)[2] for j in robot.arm_joints}
    assert types == {p.JOINT_REVOLUTE}
    assert robot.lower.shape == robot.upper.shape == (7,) and np.all(robot.lower < robot.upper)


@pytest.mark.parametrize("name, side", list(REFERENCE_LIMITS))
def test_limits_match_reference(make_robot, name, side):
    robot = make_robot(name, side)
    expected = np.array(REFERENCE_LIMITS[(name, side)])
    assert np.allclose(robot.lower, expected[:, 0], atol=1e-3)
    assert np.allclose(robot.upper, expected[:, 1], atol=1e-3)
    for j, lo, hi in zip(robot.arm_joints, robot.lower, robot.upper):  # the URDF agrees where bounded
        info = p.getJointInfo(robot.body, j, physicsClientId=robot.client)
        if hi < UNBOUNDED:
            assert (info[8], info[9]) == pytest.approx((lo, hi))


@pytest.mark.parametrize("name", ["baxter", "pr2"])
def test_prepare_tucks_the_idle_arm_and_opens_the_gripper(make_robot, name):
    robot = make_robot(name, "right")
    idle, arm = robot.spec.arms["left"], robot.spec.arms["right"]
    _steps(robot, 50)
    states = p.getJointStates(robot.body, robot.joints(idle.joints).tolist(), physicsClientId=robot.client)
    assert np.allclose([s[0] for s in states], idle.tuck_pose, atol=1e-3)
    states = p.getJointStates(robot.body, robot.gripper_joints.tolist(), physicsClientId=robot.client)
    assert np.allclose([s[0] for s in states], arm.gripper_opening["feeding"], atol=1e-3)


@pytest.mark.parametrize("name", list(ROBOTS))
def test_ik_reaches_a_reachable_pose(make_robot, name):
    robot = make_robot(name)
    rng = np.random.default_rng(7)
    for _ in range(3):
        q = _random_q(robot, rng)
        robot.set_arm(q)
        pos, orn = robot.ee_pose()
        errors = []
        for _ in range(5):  # restarts near the goal, as a placement search would use
            robot.set_arm(np.clip(q + rng.normal(0, 0.2, 7), robot.lower, robot.upper))
            robot.set_arm(robot.ik(pos, orn))
            errors.append(np.linalg.norm(robot.ee_pose()[0] - pos))
        assert min(errors) < 0.01


@pytest.mark.parametrize("name", list(ROBOTS))
def test_jacobian_matches_finite_differences(make_robot, name):
    robot = make_robot(name)
    q, h = _random_q(robot, np.random.default_rng(3)), 1e-3
    numeric = np.zeros((6, 7))
    for k in range(7):
        dq = np.eye(7)[k] * h
        robot.set_arm(q + dq)
        pos_plus, orn_plus = robot.ee_pose()
        robot.set_arm(q - dq)
        pos_minus, orn_minus = robot.ee_pose()
        numeric[:3, k] = (pos_plus - pos_minus) / (2 * h)
        numeric[3:, k] = _rotation_vector(orn_minus, orn_plus) / (2 * h)
    assert np.allclose(robot.jacobian(q), numeric, atol=2e-3)


@pytest.mark.parametrize("name", list(ROBOTS))
def test_held_arm_stays_put_without_gravity(make_robot, name):
    robot = make_robot(name)
    q = _random_q(robot, np.random.default_rng(5))
    robot.set_arm(q)
    _command(robot, q)
    _steps(robot, 200)
    assert np.abs(robot.arm_angles() - q).max() < 1e-3


@pytest.mark.parametrize("name", list(ROBOTS))
def test_action_moves_a_mid_arm_joint_about_0_03_per_step(make_robot, name):
    """Target = measured + 0.25 on one joint, 5 frames a step: the joint creeps ~0.03 rad a step."""
    robot = make_robot(name)
    robot.set_arm(_mid(robot))
    joint, moves = 3, []
    for _ in range(5):
        q = robot.arm_angles()
        _command(robot, q + 0.25 * np.eye(7)[joint])
        _steps(robot, 5)
        moves.append(robot.arm_angles()[joint] - q[joint])
    # From rest the 1 N m cap limits the first steps (~0.01-0.025 rad); then the ideal
    # 0.25 * (1 - (1 - 0.025)^5) = 0.0297 per step is reached.
    assert 0.005 < moves[0] <= moves[-1]
    assert moves[-1] == pytest.approx(0.0297, abs=2e-3)


def test_unknown_robot_names_the_valid_ones():
    with pytest.raises(ValueError, match="unknown robot 'r2d2'") as excinfo:
        robot_spec("r2d2")
    assert all(name in str(excinfo.value) for name in ROBOTS)
    with pytest.raises(ValueError, match="valid robots"):
        Robot(-1, "r2d2", "feeding")
