"""Fast checks of the primitive bodies: human, furniture, tools."""
from __future__ import annotations

import numpy as np
import pybullet as p
import pytest
from humanaware_envs.bodies import furniture, tools
from humanaware_envs.bodies import human as H

ALL_JOINTS = [j for j in range(H.NUM_JOINTS) if j != H.FIXED_JOINT]
GENDERS = ("male", "female")


@pytest.fixture
def client():
    cid = p.connect(p.DIRECT)
    p.setGravity(0, 0, 0, physicsClientId=cid)
    p.setTimeStep(0.02, physicsClientId=cid)
    yield cid
    p.disconnect(cid)


def _closest(client: int, a: int, b: int, dist: float = 0.1, **kw) -> float:
    return min((cp[8] for cp in p.getClosestPoints(a, b, dist, physicsClientId=client, **kw)), default=np.inf)


def _particles(client: int, origin, lattice) -> list[int]:
    shape = p.createCollisionShape(p.GEOM_SPHERE, radius=0.005, physicsClientId=client)
    return [p.createMultiBody(0.001, shape, -1, np.add(origin, off), physicsClientId=client) for off in lattice]


def _step_with_particle_gravity(client: int, particles: list[int], n: int) -> None:
    for _ in range(n):
        for b in particles:
            pos = p.getBasePositionAndOrientation(b, physicsClientId=client)[0]
            p.applyExternalForce(b, -1, (0, 0, -0.001 * 9.81), pos, p.WORLD_FRAME, physicsClientId=client)
        p.stepSimulation(physicsClientId=client)


def _positions(client: int, bodies: list[int]) -> np.ndarray:
    return np.array([p.getBasePositionAndOrientation(b, physicsClientId=client)[0] for b in bodies])


# ------------------------------------------------------------------------------------------ human


def test_structure_and_axes(client):
    h = H.Human(client, "male", H.HEAD_JOINTS)
    assert p.getNumJoints(h.body, physicsClientId=client) == h.num_links == 44
    info = {j: p.getJointInfo(h.body, j, physicsClientId=client) for j in (3, 4, 5, 20, 24, 31)}
    assert info[24][2] == p.JOINT_FIXED
    assert all(info[j][2] == p.JOINT_REVOLUTE for j in (3, 4, 5, 20, 31))
    assert info[3][13] == (0.0, 1.0, 0.0) and info[4][13] == (1.0, 0.0, 0.0) and info[20][13] == (1.0, 0.0, 0.0)
    parents = {j: p.getJointInfo(h.body, j, physicsClientId=client)[16] for j in (0, 3, 10, 20, 24, 28, 35, 41)}
    assert parents == {0: -1, 3: 2, 10: -1, 20: -1, 24: -1, 28: 27, 35: 27, 41: 40}
    assert h.face_links == (42, 43)
    for link in h.face_links:  # after the 42 joints, on fixed joints to the head
        info = p.getJointInfo(h.body, link, physicsClientId=client)
        assert info[2] == p.JOINT_FIXED and info[16] == H.HEAD


@pytest.mark.parametrize("gender", GENDERS)
def test_one_primitive_per_link_and_the_head_keeps_its_mass(client, gender):
    spec = H.SPECS[gender]
    h = H.Human(client, gender, H.HEAD_JOINTS)
    counts = [len(p.getCollisionShapeData(h.body, link, physicsClientId=client)) for link in range(-1, h.num_links)]
    assert max(counts) == 1
    assert all(counts[link + 1] == 1 for link in h.head_links)
    head = p.getDynamicsInfo(h.body, H.HEAD, physicsClientId=client)
    assert head[0] == pytest.approx(H.MASS_FRACTIONS[H.HEAD] * spec.mass)
    assert [p.getDynamicsInfo(h.body, link, physicsClientId=client)[0] for link in h.face_links] == [0.0, 0.0]
    # the inertia of the three-primitive head: a box filling cranium and face (Bullet's compound rule)
    lo = np.array([-spec.cranium[0], -(spec.cranium[0] + spec.cranium[1] / 2), spec.face[0][1][2] - spec.face[0][0]])
    hi = np.array([spec.cranium[0], spec.cranium[0] + spec.cranium[1] / 2, spec.cranium[2][2] + spec.cranium[0]])
    lx, ly, lz = (hi - lo) ** 2
    assert head[2] == pytest.approx(np.array([ly + lz, lx + lz, lx + ly]) * head[0] / 12)
    for link, (radius, centre) in zip(h.face_links, spec.face):  # the face spheres, where they were
        pos, orn = h.link_pose(link)
        head_pos, head_orn = h.link_pose(H.HEAD)
        assert pos == pytest.approx(head_pos + np.array(p.getMatrixFromQuaternion(head_orn)).reshape(3, 3) @ centre)
        assert p.getCollisionShapeData(h.body, link, physicsClientId=client)[0][3][0] == radius


def test_limit_table_and_scale(client):
    h = H.Human(client, "female", H.RIGHT_ARM_JOINTS)
    assert h.base_lower[3] == pytest.approx(np.deg2rad(5)) and h.base_upper[3] == pytest.approx(np.deg2rad(198))
    assert h.base_lower[13] == pytest.approx(np.deg2rad(-198)) and h.base_upper[13] == pytest.approx(np.deg2rad(-5))
    assert h.base_lower[19] == pytest.approx(np.deg2rad(-47)) and h.base_upper[19] == pytest.approx(np.deg2rad(27))
    assert (h.base_lower[24], h.base_upper[24]) == (0.0, 0.0)
    assert h.base_lower[36] == pytest.approx(np.deg2rad(-45)) and h.base_upper[41] == pytest.approx(np.deg2rad(43))
    h.set_limit_scale(0.5)
    np.testing.assert_allclose(h.all_lower[:24], 0.5 * h.base_lower[:24])
    np.testing.assert_allclose(h.all_upper[24:], h.base_upper[24:])  # legs and waist unscaled
    np.testing.assert_allclose(h.upper, 0.5 * h.base_upper[:10])


@pytest.mark.parametrize("gender, height", [("male", 1.733), ("female", 1.584)])
def test_standing_height_and_mass(client, gender, height):
    h = H.Human(client, gender, ALL_JOINTS)
    boxes = [p.getAABB(h.body, link, physicsClientId=client) for link in range(-1, h.num_links)]
    top, bottom = max(b[1][2] for b in boxes), min(b[0][2] for b in boxes)
    assert top - bottom == pytest.approx(height, abs=0.05)
    assert bottom == pytest.approx(0.0, abs=0.01)
    masses = [p.getDynamicsInfo(h.body, link, physicsClientId=client)[0] for link in range(-1, h.num_links)]
    assert masses[0] == 0.0  # static chest
    assert sum(masses) == pytest.approx(0.9 * H.SPECS[gender].mass)
    head_only = H.Human(client, gender, H.HEAD_JOINTS)
    total = sum(p.getDynamicsInfo(head_only.body, link, physicsClientId=client)[0] for link in range(h.num_links))
    assert total == pytest.approx(0.08 * H.SPECS[gender].mass)  # neck + head; the rest is rigid


@pytest.mark.parametrize("gender", GENDERS)
def test_mouth_outside_face_and_cheek_inside(client, gender):
    spec = H.SPECS[gender]
    h = H.Human(client, gender, H.HEAD_JOINTS, spec.wheelchair_base)
    h.set_pose({20: 0.1, 21: 0.3, 22: -0.2, 23: 0.4})
    particle = _particles(client, h.mouth_position(), [(0, 0, 0)])[0]
    gap = min(_closest(client, particle, h.body, linkIndexB=link) for link in h.head_links) + 0.005  # to the face
    assert 0.01 <= gap <= 0.02
    assert _closest(client, particle, h.body) > 0.0
    r, centre = spec.face[0]
    direction = np.array([0.6, -0.7, 0.3]) / np.linalg.norm([0.6, -0.7, 0.3])
    pos, orn = h.link_pose(H.HEAD)
    rot = np.array(p.getMatrixFromQuaternion(orn)).reshape(3, 3)
    cheek = pos + rot @ (np.array(centre) + (r + 0.004) * direction)
    p.resetBasePositionAndOrientation(particle, cheek, (0, 0, 0, 1), physicsClientId=client)
    assert _closest(client, particle, h.body, linkIndexB=h.face_links[0]) < 0.0


def test_face_links_move_and_collide_with_the_head(client):
    """A push on a face sphere drives a controllable head; face and cranium filter static bodies alike."""
    spec = H.SPECS["male"]
    radius = spec.face[0][0]
    box = p.createCollisionShape(p.GEOM_BOX, halfExtents=(0.02,) * 3, physicsClientId=client)
    ball = p.createCollisionShape(p.GEOM_SPHERE, radius=0.02, physicsClientId=client)
    for joints, head_moves in ((H.HEAD_JOINTS, True), (H.RIGHT_ARM_JOINTS, False)):
        h = H.Human(client, "male", joints, spec.wheelchair_base)
        face, (head, _) = h.link_pose(h.face_links[0])[0], h.link_pose(H.HEAD)
        crown = head + (0.0, 0.0, spec.cranium[2][2] + spec.cranium[0])
        walls = [p.createMultiBody(0.0, box, -1, pos, physicsClientId=client)  # static, 2 mm deep
                 for pos in (face + (0.0, -radius - 0.018, 0.0), crown + (0.0, 0.0, 0.018))]
        p.performCollisionDetection(physicsClientId=client)
        touched = [{cp[4] for cp in p.getContactPoints(w, h.body, physicsClientId=client)} for w in walls]
        assert touched == [{h.face_links[0]}, {H.HEAD}] or touched == [set(), set()]
        for wall in walls:
            p.removeBody(wall, physicsClientId=client)
        side = np.array([0.8, -0.6, 0.0])  # towards the person's left cheek
        pusher = p.createMultiBody(1.0, ball, -1, face + (radius + 0.021) * side, physicsClientId=client)
        q0 = h.joint_angles(H.HEAD_JOINTS)
        touched = set()
        for _ in range(10):
            pos = p.getBasePositionAndOrientation(pusher, physicsClientId=client)[0]
            p.applyExternalForce(pusher, -1, -20 * side, pos, p.WORLD_FRAME, physicsClientId=client)
            p.stepSimulation(physicsClientId=client)
            touched |= {cp[4] for cp in p.getContactPoints(pusher, h.body, physicsClientId=client)}
        assert h.face_links[0] in touched and touched <= set(h.head_links)
        assert (np.abs(h.joint_angles(H.HEAD_JOINTS) - q0).max() > 0.01) == head_moves
        for body in (h.body, pusher):
            p.removeBody(body, physicsClientId=client)


def test_rigid_and_controllable_joints(client):
    h = H.Human(client, "male", H.RIGHT_ARM_JOINTS, H.SPECS["male"].wheelchair_base)
    h.set_pose(H.SEATED_POSE)
    q0 = h.joint_angles(ALL_JOINTS)
    target = h.joint_angles()
    p.setJointMotorControlArray(h.body, h.controllable.tolist(), p.POSITION_CONTROL, targetPositions=target,
                                positionGains=[0.05] * 10, forces=[1.0] * 10, physicsClientId=client)
    for _ in range(50):
        for link in (H.RIGHT_ELBOW, H.LEFT_ELBOW, H.RIGHT_SHIN):
            p.applyExternalForce(h.body, link, (0, 50, 0), h.link_pose(link)[0], p.WORLD_FRAME,
                                 physicsClientId=client)
        p.stepSimulation(physicsClientId=client)
    dq = np.abs(h.joint_angles(ALL_JOINTS) - q0)
    rigid = [i for i, j in enumerate(ALL_JOINTS) if j >= 10]
    assert dq[rigid].max() < 1e-9
    assert dq[:10].max() > 0.05


def test_fully_static_person(client):
    h = H.Human(client, "female", ())
    assert h.joint_angles().shape == (0,) and h.clamp_to_limits().shape == (0,)
    h.set_pose(H.SEATED_POSE)
    assert h.joint_angles([31]) == pytest.approx([np.deg2rad(80)])


def test_bad_controllable_set(client):
    with pytest.raises(ValueError, match="below it"):
        H.Human(client, "male", [23])
    with pytest.raises(ValueError, match="fixed waist"):
        H.Human(client, "male", [24])
    with pytest.raises(ValueError, match="not revolute"):
        H.Human(client, "male", [H.FIRST_FACE_LINK])
    h = H.Human(client, "male", H.HEAD_JOINTS)
    with pytest.raises(ValueError, match="not a revolute joint"):
        h.set_pose({H.FIRST_FACE_LINK: 0.0})


def test_set_pose_and_clamp_to_limits(client):
    h = H.Human(client, "male", H.RIGHT_ARM_JOINTS)
    h.set_limit_scale(0.5)
    h.set_pose({3: 0.0, 6: -2.0})
    assert h.joint_angles([3, 6]) == pytest.approx([0.5 * np.deg2rad(5), 0.5 * np.deg2rad(-128)])
    h.set_pose(np.zeros(10))
    p.resetJointState(h.body, 4, 2.0, 1.0, physicsClientId=client)     # above 0.5 * 61 deg
    p.resetJointState(h.body, 8, -1.0, -1.0, physicsClientId=client)   # below 0.5 * -81 deg
    p.resetJointState(h.body, 5, 0.2, 0.3, physicsClientId=client)     # inside
    q = h.clamp_to_limits()
    states = p.getJointStates(h.body, [4, 8, 5], physicsClientId=client)
    assert [s[0] for s in states] == pytest.approx([h.upper[4], h.lower[8], 0.2])
    assert [s[1] for s in states] == pytest.approx([0.0, 0.0, 0.3])
    assert q == pytest.approx(h.joint_angles())


def test_self_collision_pairs(client):
    def expected(a: int, b: int) -> bool:
        a, b = (H.HEAD if link >= H.FIRST_FACE_LINK else link for link in (a, b))  # the face is part of the head
        return ((3 <= a <= 9 and (b == -1 or b >= 10)) or (13 <= a <= 19 and (b <= 9 or b >= 20))
                or (28 <= a <= 34 and (b <= 23 or b >= 35)) or (35 <= a <= 41 and (b <= 23 or 28 <= b <= 34)))
    links = range(-1, H.NUM_JOINTS + 2)  # the joints' links and two face links
    for a in links:
        for b in links:
            if a == b:
                continue
            ga, ma = H._group_mask(H._link_class(a), static=False)
            gb, mb = H._group_mask(H._link_class(b), static=False)
            assert bool(ga & mb and gb & ma) == (expected(a, b) or expected(b, a)), (a, b)
    h = H.Human(client, "male", ALL_JOINTS)
    p.stepSimulation(physicsClientId=client)
    pairs = {(cp[3], cp[4]) for cp in p.getContactPoints(h.body, h.body, physicsClientId=client)}
    assert (H.RIGHT_WRIST, H.RIGHT_THIGH) in pairs or (H.RIGHT_THIGH, H.RIGHT_WRIST) in pairs
    assert all(expected(a, b) or expected(b, a) for a, b in pairs)


def test_wiping_targets():
    for gender, (n_up, n_fore) in (("male", (81, 48)), ("female", (56, 35))):
        up, fore = H.arm_surface_targets(gender)
        assert up.shape == (n_up, 3) and fore.shape == (n_fore, 3)
        r, length = H.SPECS[gender].upper_arm
        np.testing.assert_allclose(np.hypot(up[:, 0], up[:, 1]), r)
        n_rings = int(length // 0.03)
        assert up[0] == pytest.approx([0.0, -r, -length / (n_rings + 1)])  # theta = 0 along -y
        assert up[1, 0] < 0  # theta grows towards -x
        assert up[:, 2].min() > -length and up[:, 2].max() < 0


# ---------------------------------------------------------------------------------- furniture


@pytest.mark.parametrize("gender", GENDERS)
def test_seated_in_wheelchair_and_parking(client, gender):
    chair = furniture.wheelchair(client)
    h = H.Human(client, gender, H.HEAD_JOINTS, H.SPECS[gender].wheelchair_base)
    h.set_pose(H.SEATED_POSE)
    gap = _closest(client, h.body, chair)
    assert -0.005 < gap < 0.01  # sits on the seat, no deep intersection
    h.park()
    p.stepSimulation(physicsClientId=client)
    assert not p.getContactPoints(h.body, physicsClientId=client)
    h.place(H.SPECS[gender].wheelchair_base)
    assert _closest(client, h.body, chair) == pytest.approx(gap)


@pytest.mark.parametrize("gender", GENDERS)
def test_lying_on_bed(client, gender):
    bed = furniture.hospital_bed(client)
    h = H.Human(client, gender, H.RIGHT_ARM_JOINTS, H.BED_BASE_POS, H.BED_BASE_ORN)
    assert 0.0 <= _closest(client, h.body, bed, linkIndexA=H.HEAD) < 0.02  # head just above the pillow
    assert 0.0 < _closest(client, h.body, bed, 0.2) and _closest(client, h.body, bed, 0.2, linkIndexA=H.HIPS) < 0.07
    assert p.getDynamicsInfo(bed, -1, physicsClientId=client)[1] == pytest.approx(furniture.BED_FRICTION)


def test_table_and_bowl(client):
    table = furniture.table(client)
    lo, hi = p.getAABB(table, -1, physicsClientId=client)
    assert hi[2] == pytest.approx(0.725) and lo[2] == pytest.approx(0.675)
    assert (hi[0] - lo[0], hi[1] - lo[1]) == pytest.approx((1.5, 1.0))
    bowl = furniture.bowl(client)
    assert p.getAABB(bowl, -1, physicsClientId=client)[0][2] == pytest.approx(0.725, abs=1e-3)


# -------------------------------------------------------------------------------------- tools


def _hold(client: int, body: int, pos) -> None:
    p.createConstraint(body, -1, -1, -1, p.JOINT_FIXED, (0, 0, 0), (0, 0, 0), pos, physicsClientId=client)


def test_spoon_holds_food(client):
    origin = (0.3, 0.2, 1.0)
    spoon = tools.spoon(client, origin)
    _hold(client, spoon, origin)
    food = _particles(client, origin, [(0.01 * i - 0.005, 0.01 * j, 0.01 * k + 0.01)
                                       for i in range(2) for j in range(2) for k in range(2)])
    _step_with_particle_gravity(client, food, 25)
    assert (np.linalg.norm(_positions(client, food) - origin, axis=1) < 0.03).sum() >= 7


def test_cup_holds_water(client):
    p.setPhysicsEngineParameter(numSubSteps=4, numSolverIterations=10, physicsClientId=client)
    origin = np.array((0.3, 0.2, 1.0))
    cup = tools.cup(client, origin)
    _hold(client, cup, origin)
    water = _particles(client, origin, [(0.01 * i - 0.02, 0.01 * j - 0.02, 0.01 * k + 0.075)
                                        for i in range(4) for j in range(4) for k in range(4)])
    _step_with_particle_gravity(client, water, 50)
    rel = _positions(client, water) - origin
    inside = (np.hypot(rel[:, 0], rel[:, 1]) < tools.CUP_INNER_RADIUS) & (rel[:, 2] > tools.CUP_BOTTOM[2]) \
        & (rel[:, 2] < tools.CUP_TOP[2])
    assert inside.all()


#: the reference cup's mean inner radius (plastic_coffee_cup_vhacd.obj, scale 0.045) at heights of its body
#: frame, from ray casts out of its axis in 24 directions (benchmarks/cup_outflow.py's docs, issue 32)
REFERENCE_CUP_RADIUS = {0.015: 0.0305, 0.03: 0.0323, 0.05: 0.0346, 0.07: 0.0371, 0.09: 0.0396, 0.10: 0.0404,
                        0.11: 0.0405, 0.125: 0.0404}
#: and its mean outer radius, from ray casts towards its axis
REFERENCE_CUP_OUTER = {0.05: 0.0392, 0.09: 0.0436, 0.11: 0.0465, 0.125: 0.0479}


def _mean_hit_radius(client: int, cup: int, z: float, inwards: bool) -> float:
    """The mean radius at which rays at height ``z`` in 28 directions meet the cup (from its axis, or towards it)."""
    ends = np.array([(0.1 * np.cos(a), 0.1 * np.sin(a), z) for a in np.linspace(0, 2 * np.pi, 28, endpoint=False)])
    axis = np.tile((0.0, 0.0, z), (len(ends), 1))
    hits = p.rayTestBatch(*((ends, axis) if inwards else (axis, ends)), physicsClientId=client)
    assert all(hit[0] == cup for hit in hits), z
    return float(np.mean([0.1 * (1 - hit[2] if inwards else hit[2]) for hit in hits]))


def test_the_cups_inner_profile_is_the_references(client):
    """Ray casts out of the tapered cup's axis find its inner face within 0.5 mm of the reference's, on average
    over 28 directions: the cone and the straight top that holds the water of a cup turned to 90°; and its outer
    face within 1.5 mm (the thicker top that keeps the lip off a face the cup presses on)."""
    cup = tools.cup(client, (0.0, 0.0, 0.0))
    for z, radius in REFERENCE_CUP_RADIUS.items():
        assert _mean_hit_radius(client, cup, z, inwards=False) == pytest.approx(radius, abs=5e-4), z
    for z, radius in REFERENCE_CUP_OUTER.items():
        assert _mean_hit_radius(client, cup, z, inwards=True) == pytest.approx(radius, abs=1.5e-3), z
    floor = p.rayTest((0.01, 0.0, 0.1), (0.01, 0.0, -0.05), physicsClientId=client)[0]
    assert 0.1 - 0.15 * floor[2] == pytest.approx(tools.CUP_FLOOR_Z, abs=1e-4)


@pytest.mark.parametrize("name", ["spoon", "cup"])
def test_tool_core_is_inside_the_solid(client, name):
    """The spill check's shortcut: a particle within 10 cm of the core always has tool surface
    within 10 cm, because the core lies inside the tool's solid."""
    rng = np.random.default_rng(0)
    orn = p.getQuaternionFromEuler(rng.uniform(-np.pi, np.pi, 3))
    origin = np.array((0.3, 0.2, 1.0))
    tool = getattr(tools, name)(client, origin, orn)
    core = np.array(p.multiplyTransforms(origin, orn, tools.TOOL_CORE[name], (0, 0, 0, 1))[0])
    probe = _particles(client, core, [(0.0, 0.0, 0.0)])[0]
    assert _closest(client, probe, tool) < 0  # the particle at the core penetrates the tool
    for _ in range(30):
        direction = rng.normal(size=3)
        pos = core + 0.0999 * direction / np.linalg.norm(direction)
        p.resetBasePositionAndOrientation(probe, pos.tolist(), (0, 0, 0, 1), physicsClientId=client)
        assert p.getClosestPoints(probe, tool, 0.1, physicsClientId=client)


def test_upstream_frame_correction():
    reference = p.getQuaternionFromEuler((0.3, -0.2, 1.1))  # any reference tool orientation
    ours = p.multiplyTransforms((0, 0, 0), reference, (0, 0, 0), tools.UPSTREAM_TO_BODY["cup"])[1]
    r_ref = np.array(p.getMatrixFromQuaternion(reference)).reshape(3, 3)
    r_ours = np.array(p.getMatrixFromQuaternion(ours)).reshape(3, 3)
    np.testing.assert_allclose(r_ours[:, 2], r_ref[:, 1], atol=1e-6)   # our up = reference mesh +y
    np.testing.assert_allclose(r_ours[:, 1], -r_ref[:, 2], atol=1e-6)  # our -y (handle) = reference +z


def test_wiper(client):
    wiper = tools.wiper(client, (0, 0, 1))
    assert p.getNumJoints(wiper, physicsClientId=client) == 2
    assert [p.getDynamicsInfo(wiper, link, physicsClientId=client)[0] for link in (-1, 0, 1)] == [0.1] * 3
    bottoms = [p.getAABB(wiper, link, physicsClientId=client)[0][2] for link in (-1, 0, 1)]
    assert bottoms[tools.WIPER_CLOTH_LINK + 1] == pytest.approx(1 - 0.035 - 0.004 - 0.0025)
    assert bottoms[2] == min(bottoms)  # the cloth is the lowest surface
