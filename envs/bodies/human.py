"""The person: a 42-joint PyBullet multibody built from primitive shapes.

Facts come from Assistive Gym's human model (docs/environments.md). World and body axes: the person faces
body −y, their right side is body −x, up is body +z. The chest is the (static) base.

One primitive per link. In stock PyBullet (3.2.7) a moving link with a compound collision shape
(several primitives) makes contacts depend on the simulation's history, so a re-run episode after
a reset drifts (1e-9 … 1e-2). The head has three primitives (cranium capsule, two face spheres):
the cranium stays on the head link (23) and each face sphere is its own link on a fixed joint to
the head (links 42, 43, … after the 42 joints, so joint indices 0–41 are unchanged; a task's face may
have more spheres, e.g. Drinking's nose, ``LIPS_FACE``).
The face links are massless (rather than a share of the head mass): the head link keeps the whole
head mass at the same centre of mass and, when controllable, the inertia the three-primitive head
had (Bullet's box inertia of the compound's bounding box, set explicitly), so the head's dynamics
are exactly those of the former compound link. A massless leaf on a fixed joint adds no degree of
freedom and nothing to the articulated inertia; contacts on it act on the head. For collision
filtering a face link counts as dynamic exactly when the head is.

Rigidity of the joints that are not controllable. As in the reference, their links get mass 0.
In stock PyBullet (3.2.7, Featherstone) a revolute joint whose whole subtree has zero mass gets a
zero articulated inertia, so the solver gives it no acceleration: it is exactly rigid, whatever
force or contact acts on it, and it costs nothing extra. A zero-mass link with a massive descendant
is *not* rigid (it swings freely), so ``build_human`` refuses a ``controllable`` set in which a
non-controllable joint has a controllable descendant (the task groups, head and right arm, are
leaves, so they are fine). Zero-mass links also take Bullet's "static" collision group: they do not
generate contacts with other static bodies (furniture), exactly like Bullet's own default.

Every joint's default velocity motor is disabled: on zero-mass joints those motors cost about
15 us per joint and step (0.69 ms per person per step with them, 0.05 ms without).
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Mapping, Sequence

import numpy as np
import pybullet as p

__all__ = [
    "NUM_JOINTS", "FIRST_FACE_LINK", "JOINT_NAMES", "JOINT_AXES", "FIXED_JOINT",
    "LIMIT_SCALED",
    "RIGHT_ARM_JOINTS", "LEFT_ARM_JOINTS", "HEAD_JOINTS", "RIGHT_LEG_JOINTS", "LEFT_LEG_JOINTS",
    "BASE", "RIGHT_PECS", "RIGHT_SHOULDER", "RIGHT_ELBOW", "RIGHT_WRIST", "LEFT_PECS", "LEFT_SHOULDER",
    "LEFT_ELBOW", "LEFT_WRIST", "NECK", "HEAD", "WAIST", "HIPS", "RIGHT_THIGH", "RIGHT_SHIN",
    "RIGHT_FOOT", "LEFT_THIGH", "LEFT_SHIN", "LEFT_FOOT",
    "HumanSpec", "SPECS", "MASS_FRACTIONS", "BASE_LOWER_DEG", "BASE_UPPER_DEG",
    "SEATED_POSE", "BED_BASE_POS", "BED_BASE_ORN", "PARK_POS", "WIPE_CAPSULES",
    "build_human", "human_spec", "face_links", "Human", "arm_surface_targets", "Face", "LIPS_FACE",
]

# --------------------------------------------------------------------------------------------
# Structure (section 2.1): PyBullet joint index == link index == position in these tables.
# --------------------------------------------------------------------------------------------

#: joints of the person (0..41): the revolute joints and the fixed waist joint of the reference
NUM_JOINTS = 42
#: the first face sphere's link: each sphere is a massless link on a fixed joint to the head (one primitive
#: per link), numbered after the 42 joints' links (``Human.face_links``, ``Human.num_links``)
FIRST_FACE_LINK = NUM_JOINTS
FIXED_JOINT = 24  # the waist joint; every other joint is single-axis revolute

_X, _Y, _Z = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)
_ARM_AXES = (_X, _Y, _Z, _Y, _X, _Z, _X, _Z, _X, _Y)  # pecs x y z, shoulder "x"(y) "y"(x) z, elbow, roll, wrist
_LEG_AXES = (_X, _Y, _Z, _X, _X, _Y, _Z)  # hip x y z, knee, ankle x y z
JOINT_AXES: tuple[tuple[float, float, float], ...] = (
    _ARM_AXES + _ARM_AXES + (_X, _X, _Y, _Z) + (_Z, _X, _Y, _Z) + _LEG_AXES + _LEG_AXES
)  # joint 24 is fixed; its entry is unused

_ARM_NAMES = ("pecs_x", "pecs_y", "pecs_z", "shoulder_x", "shoulder_y", "shoulder_z", "elbow",
              "forearm_roll", "wrist_x", "wrist_y")
_LEG_NAMES = ("hip_x", "hip_y", "hip_z", "knee", "ankle_x", "ankle_y", "ankle_z")
JOINT_NAMES: tuple[str, ...] = (
    tuple(f"right_{n}" for n in _ARM_NAMES) + tuple(f"left_{n}" for n in _ARM_NAMES)
    + ("neck", "head_x", "head_y", "head_z", "waist_fixed", "waist_x", "waist_y", "waist_z")
    + tuple(f"right_{n}" for n in _LEG_NAMES) + tuple(f"left_{n}" for n in _LEG_NAMES)
)

RIGHT_ARM_JOINTS = tuple(range(0, 10))
LEFT_ARM_JOINTS = tuple(range(10, 20))
HEAD_JOINTS = (20, 21, 22, 23)  # neck + head x, y, z
RIGHT_LEG_JOINTS = tuple(range(28, 35))
LEFT_LEG_JOINTS = tuple(range(35, 42))

# Named links (the geometry sits on the last link of each joint group).
BASE = -1
RIGHT_PECS, RIGHT_SHOULDER, RIGHT_ELBOW, RIGHT_WRIST = 2, 5, 7, 9
LEFT_PECS, LEFT_SHOULDER, LEFT_ELBOW, LEFT_WRIST = 12, 15, 17, 19
NECK, HEAD, WAIST, HIPS = 20, 23, 24, 27
RIGHT_THIGH, RIGHT_SHIN, RIGHT_FOOT = 30, 31, 34
LEFT_THIGH, LEFT_SHIN, LEFT_FOOT = 37, 38, 41

_PARENTS: tuple[int, ...] = (
    (-1, 0, 1, 2, 3, 4, 5, 6, 7, 8)            # right arm, from the chest
    + (-1, 10, 11, 12, 13, 14, 15, 16, 17, 18)  # left arm
    + (-1, 20, 21, 22)                          # neck, head
    + (-1, 24, 25, 26)                          # waist (fixed) and waist x y z
    + (27, 28, 29, 30, 31, 32, 33)              # right leg, from the hips
    + (27, 35, 36, 37, 38, 39, 40)              # left leg
)

# --------------------------------------------------------------------------------------------
# Limits (section 2.3, degrees). The left side mirrors the right: rotations about y and z flip.
# --------------------------------------------------------------------------------------------

_RIGHT_ARM_LIMITS = ((-10, 10), (-10, 30), (-35, 35), (5, 198), (-188, 61), (-90, 90), (-128, 0),
                     (-90, 90), (-81, 90), (-27, 47))
_HEAD_LIMITS = ((-10, 20), (-50, 50), (-34, 34), (-70, 70))
_WAIST_LIMITS = ((0, 0), (-75, 30), (-30, 30), (-30, 30))
_RIGHT_LEG_LIMITS = ((-127, 30), (-40, 45), (-45, 40), (0, 130), (-35, 38), (-23, 24), (-43, 35))


def _mirror(limits: Sequence[tuple[float, float]], axes: Sequence[tuple[float, float, float]]):
    return tuple((lo, hi) if ax == _X else (-hi, -lo) for (lo, hi), ax in zip(limits, axes))


_LIMITS_DEG = (_RIGHT_ARM_LIMITS + _mirror(_RIGHT_ARM_LIMITS, _ARM_AXES) + _HEAD_LIMITS + _WAIST_LIMITS
               + _RIGHT_LEG_LIMITS + _mirror(_RIGHT_LEG_LIMITS, _LEG_AXES))
BASE_LOWER_DEG = np.array([lo for lo, _ in _LIMITS_DEG], dtype=float)
BASE_UPPER_DEG = np.array([hi for _, hi in _LIMITS_DEG], dtype=float)
#: joints whose limits are multiplied by ``limit_scale``: arms (incl. pecs), neck and head
LIMIT_SCALED = np.arange(NUM_JOINTS) < 24

# --------------------------------------------------------------------------------------------
# Mass (section 2.4): fraction of the total mass per link; all other links are massless.
# The base entry is not used: the chest is static (mass 0), so the body weighs 0.9 m.
# --------------------------------------------------------------------------------------------

MASS_FRACTIONS: dict[int, float] = {
    BASE: 0.10, RIGHT_PECS: 0.05, LEFT_PECS: 0.05, NECK: 0.01, HEAD: 0.07,
    RIGHT_SHOULDER: 0.033, LEFT_SHOULDER: 0.033, RIGHT_ELBOW: 0.019, LEFT_ELBOW: 0.019,
    RIGHT_WRIST: 0.0065, LEFT_WRIST: 0.0065, 26: 0.13, HIPS: 0.14,
    RIGHT_THIGH: 0.105, LEFT_THIGH: 0.105, RIGHT_SHIN: 0.0475, LEFT_SHIN: 0.0475,
    RIGHT_FOOT: 0.014, LEFT_FOOT: 0.014,
}

# --------------------------------------------------------------------------------------------
# Per-gender geometry (section 2.2). Capsules are (radius, cylinder length).
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class HumanSpec:
    """Sizes, joint offsets and placement of one gender (metres, kilograms)."""

    mass: float
    spawn_z: float                 # chest height when standing with feet on z = 0
    wheelchair_base: tuple[float, float, float]
    mouth_offset: tuple[float, float, float]   # in the head link (23) frame
    chest: tuple[float, float]
    shoulder_block: tuple[float, float, float]  # radius, length, |x offset|
    neck: tuple[float, float, float]            # radius, length, z offset
    upper_arm: tuple[float, float]
    forearm: tuple[float, float]
    hand_radius: float
    waist: tuple[float, float]
    hips: tuple[float, float, float]            # radius, length, z offset (negative)
    thigh: tuple[float, float]
    shin: tuple[float, float]
    foot: tuple[float, float, float, float]     # radius, length, y offset, z offset
    # joint offsets relative to the parent link frame
    pecs_z: float
    neck_z: float
    head_z: float
    shoulder_x: float
    elbow_z: float
    wrist_z: float
    waist_z: float
    hips_z: float
    hip_x: float
    hip_z: float
    knee_z: float
    ankle_z: float
    # head (no mesh): cranium capsule along y (radius, length, centre) and face spheres (radius, centre)
    cranium: tuple[float, float, tuple[float, float, float]]
    face: tuple[tuple[float, tuple[float, float, float]], ...]


SPECS: dict[str, HumanSpec] = {
    "male": HumanSpec(
        mass=78.4, spawn_z=1.2455, wheelchair_base=(0.0, 0.03, 0.89), mouth_offset=(0.0, -0.11, 0.03),
        chest=(0.127, 0.056), shoulder_block=(0.106, 0.0316, 0.0854), neck=(0.06, 0.124, 0.09),
        upper_arm=(0.043, 0.279), forearm=(0.033, 0.257), hand_radius=0.043, waist=(0.1205, 0.049),
        hips=(0.1335, 0.094, -0.08125), thigh=(0.08, 0.424), shin=(0.05, 0.403),
        foot=(0.05, 0.215, -0.1, -0.025),
        pecs_z=0.0708, neck_z=0.1515, head_z=0.137, shoulder_x=0.179, elbow_z=0.279, wrist_z=0.290,
        waist_z=0.156, hips_z=0.08125, hip_x=0.089, hip_z=0.08125, knee_z=0.424, ankle_z=0.428,
        cranium=(0.080, 0.050, (0.0, 0.0, 0.119)),
        face=((0.050, (0.0, -0.050, 0.0)), (0.045, (0.0, -0.045, 0.060))),
    ),
    "female": HumanSpec(
        mass=62.5, spawn_z=1.148, wheelchair_base=(0.0, 0.03, 0.86), mouth_offset=(0.0, -0.10, 0.03),
        chest=(0.127, 0.01), shoulder_block=(0.092, 0.0281, 0.0759), neck=(0.05, 0.121, 0.09),
        upper_arm=(0.0355, 0.264), forearm=(0.027, 0.234), hand_radius=0.0355, waist=(0.11, 0.009),
        hips=(0.127, 0.117, -0.075), thigh=(0.0775, 0.391), shin=(0.045, 0.367),
        foot=(0.045, 0.195, -0.09, -0.0225),
        pecs_z=0.066, neck_z=0.132, head_z=0.12, shoulder_x=0.159, elbow_z=0.264, wrist_z=0.261,
        waist_z=0.15, hips_z=0.075, hip_x=0.092, hip_z=0.075, knee_z=0.391, ankle_z=0.3895,
        cranium=(0.074, 0.046, (0.0, 0.0, 0.110)),
        face=((0.046, (0.0, -0.046, 0.0)), (0.041, (0.0, -0.042, 0.055))),
    ),
}

#: Face spheres (radius, centre in the head link frame) whose front at the mouth matches the reference's
#: head mesh: there the mesh's surface lies at head y -0.1131 (male) / -0.1015 (female) along -y at
#: mouth height (ray casts in Assistive Gym 1.0), so its mouth target (``mouth_offset``) is 3.1 / 1.5 mm
#: inside the head. The default lower face sphere sits lower and further back, leaving the target
#: 1.5-1.6 cm in front of the face. Here it is centred at mouth height, its front at the mesh's surface;
#: the upper face sphere is the default one, and a third sphere is the nose: the reference's stands
#: 0.8-1.8 cm in front of the mouth target from 2 to 5 cm above it and is gone 3 cm to either side
#: (``benchmarks/face_profile.py``), where a cup tilted towards the face meets it with its upper rim.
#: (Drinking uses this face: its water pools at the lips, and the nose holds the cup's lip off them.)
Face = tuple[tuple[float, tuple[float, float, float]], ...]
LIPS_FACE: dict[str, Face] = {
    "male": ((0.050, (0.0, -0.1131 + 0.050, 0.03)), SPECS["male"].face[1], (0.020, (0.0, -0.107, 0.065))),
    "female": ((0.046, (0.0, -0.1015 + 0.046, 0.03)), SPECS["female"].face[1], (0.017, (0.0, -0.096, 0.055))),
}

# --------------------------------------------------------------------------------------------
# Poses (section 2.9)
# --------------------------------------------------------------------------------------------

SEATED_POSE: dict[int, float] = {
    6: np.deg2rad(-90.0), 16: np.deg2rad(-90.0),   # elbows
    28: np.deg2rad(-90.0), 35: np.deg2rad(-90.0),  # hips x
    31: np.deg2rad(80.0), 38: np.deg2rad(80.0),    # knees
}
BED_BASE_POS = (-0.15, 0.2, 0.95)
BED_BASE_ORN = tuple(p.getQuaternionFromEuler((-np.pi / 2, 0.0, 0.0)))
#: where ``Human.park`` puts each gender: apart (two parked people never touch) and above the
#: ground plane, which is a half-space (below it, a parked body would be inside the ground)
PARK_POS: dict[str, tuple[float, float, float]] = {"male": (50.0, 0.0, 50.0), "female": (-50.0, 0.0, 50.0)}

_SKIN = (0.8, 0.6, 0.4, 1.0)
_ALONG_X = tuple(p.getQuaternionFromEuler((0.0, np.pi / 2, 0.0)))
_ALONG_Y = tuple(p.getQuaternionFromEuler((np.pi / 2, 0.0, 0.0)))
_IDENTITY = (0.0, 0.0, 0.0, 1.0)

# --------------------------------------------------------------------------------------------
# Self-collision (section 2.5) as collision groups: one class per body part, pairs between classes.
# --------------------------------------------------------------------------------------------

_B, _RP, _RA, _LP, _LA, _H, _W, _RL, _LL = range(9)
#: body-part class of every joint's link 0..41; the face links (42, …) belong to the head
_CLASS_OF_JOINT = [_RP] * 3 + [_RA] * 7 + [_LP] * 3 + [_LA] * 7 + [_H] * 4 + [_W] * 4 + [_RL] * 7 + [_LL] * 7
_SELF_PAIRS = {
    _RA: {_B, _LP, _LA, _H, _W, _RL, _LL},  # right arm 3-9 vs base and 10-41
    _LA: {_B, _RP, _RA, _H, _W, _RL, _LL},  # left arm 13-19 vs base..9 and 20-41
    _RL: {_B, _RP, _RA, _LP, _LA, _H, _LL},  # right leg vs base..23 and 35-41
    _LL: {_B, _RP, _RA, _LP, _LA, _H, _RL},  # left leg vs base..23 and 28-34
}
_DEFAULT_FILTER, _STATIC_FILTER = 1, 2  # Bullet's groups for other dynamic / static bodies


def _link_class(link: int) -> int:
    """Body-part class of a link (-1: the chest; the face links belong to the head)."""
    return _B if link == BASE else _H if link >= FIRST_FACE_LINK else _CLASS_OF_JOINT[link]


def _collides(a: int, b: int) -> bool:
    return b in _SELF_PAIRS.get(a, ()) or a in _SELF_PAIRS.get(b, ())


def _group_mask(cls: int, static: bool) -> tuple[int, int]:
    """Collision group and mask of a link in class ``cls``.

    Each class has a "dynamic" bit (6 + 2c) and a "static" bit (7 + 2c). Self pairs need a
    dynamic link on at least one side; the low bits keep Bullet's default behaviour against
    other bodies (a static link ignores other static bodies).
    """
    def bit(c: int, is_static: bool) -> int:
        return 1 << (6 + 2 * c + int(is_static))

    partners = [c for c in range(9) if _collides(cls, c)]
    if static:
        return bit(cls, True), sum(bit(c, False) for c in partners) | _DEFAULT_FILTER
    mask = sum(bit(c, False) | bit(c, True) for c in partners) | _DEFAULT_FILTER | _STATIC_FILTER
    return bit(cls, False), mask


# --------------------------------------------------------------------------------------------
# Builder
# --------------------------------------------------------------------------------------------

_Shape = tuple  # ("capsule", r, L, pos, orn) | ("sphere", r, pos)


def face_links(spec: HumanSpec) -> tuple[int, ...]:
    """The links of the spec's face spheres, in the order of ``spec.face``."""
    return tuple(range(FIRST_FACE_LINK, _num_links(spec)))


def _num_links(spec: HumanSpec) -> int:
    """Links of the multibody (``p.getNumJoints``): the 42 joints' and the face spheres'."""
    return FIRST_FACE_LINK + len(spec.face)


def _head_shapes(spec: HumanSpec) -> list[_Shape]:
    """The head's primitives in the head link frame: cranium, then the face spheres."""
    return ([("capsule", spec.cranium[0], spec.cranium[1], spec.cranium[2], _ALONG_Y)]
            + [("sphere", r, c) for r, c in spec.face])


def _link_shapes(spec: HumanSpec) -> dict[int, list[_Shape]]:
    """Primitive shapes per link (base = -1), in link frames: exactly one per link."""
    s = spec
    head = _head_shapes(s)
    shapes: dict[int, list[_Shape]] = {
        BASE: [("capsule", *s.chest, (0, 0, 0), _ALONG_X)],
        NECK: [("capsule", s.neck[0], s.neck[1], (0, 0, s.neck[2]), _IDENTITY)],
        HEAD: head[:1],
        # each face link's frame is its sphere's centre (``_joint_positions``)
        **{link: [("sphere", sh[1], (0, 0, 0))] for link, sh in zip(face_links(s), head[1:])},
        WAIST: [("capsule", *s.waist, (0, 0, 0), _ALONG_X)],
        HIPS: [("capsule", s.hips[0], s.hips[1], (0, 0, s.hips[2]), _ALONG_X)],
    }
    for side, sign in ((0, -1.0), (10, 1.0)):  # right (-x), left (+x)
        shapes[side + 2] = [("capsule", *s.shoulder_block[:2], (sign * s.shoulder_block[2], 0, 0), _ALONG_X)]
        shapes[side + 5] = [("capsule", *s.upper_arm, (0, 0, -s.upper_arm[1] / 2), _IDENTITY)]
        shapes[side + 7] = [("capsule", *s.forearm, (0, 0, -s.forearm[1] / 2), _IDENTITY)]
        shapes[side + 9] = [("sphere", s.hand_radius, (0, 0, -s.hand_radius))]
    for hip in (28, 35):
        shapes[hip + 2] = [("capsule", *s.thigh, (0, 0, -s.thigh[1] / 2), _IDENTITY)]
        shapes[hip + 3] = [("capsule", *s.shin, (0, 0, -s.shin[1] / 2), _IDENTITY)]
        shapes[hip + 6] = [("capsule", s.foot[0], s.foot[1], (0, s.foot[2], s.foot[3]), _ALONG_Y)]
    return shapes


def _joint_positions(spec: HumanSpec) -> list[tuple[float, float, float]]:
    """Joint (link frame) position of every link (the joints' and the face's) relative to its parent."""
    s = spec
    pos = [(0.0, 0.0, 0.0)] * _num_links(s)
    for side, sign in ((0, -1.0), (10, 1.0)):
        pos[side + 0] = (0.0, 0.0, s.pecs_z)
        pos[side + 3] = (sign * s.shoulder_x, 0.0, 0.0)
        pos[side + 6] = (0.0, 0.0, -s.elbow_z)
        pos[side + 8] = (0.0, 0.0, -s.wrist_z)
    pos[20] = (0.0, 0.0, s.neck_z)
    pos[21] = (0.0, 0.0, s.head_z)
    pos[24] = (0.0, 0.0, -s.waist_z)
    pos[25] = (0.0, 0.0, -s.hips_z)
    for hip, sign in ((28, -1.0), (35, 1.0)):
        pos[hip] = (sign * s.hip_x, 0.0, -s.hip_z)
        pos[hip + 3] = (0.0, 0.0, -s.knee_z)
        pos[hip + 4] = (0.0, 0.0, -s.ankle_z)
    for link, (_, centre) in zip(face_links(s), s.face):
        pos[link] = tuple(float(v) for v in centre)
    return pos


def _shape_aabb(shape: _Shape) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned bounding box of one primitive in its link frame."""
    if shape[0] == "sphere":
        _, r, pos = shape
        half = np.full(3, r)
    else:
        _, r, length, pos, orn = shape
        axis = np.array(p.getMatrixFromQuaternion(orn)).reshape(3, 3)[:, 2]  # capsules run along their z
        half = np.abs(axis) * length / 2 + r
    return np.asarray(pos, float) - half, np.asarray(pos, float) + half


def _compound_inertia(mass: float, shapes: list[_Shape]) -> tuple[float, float, float]:
    """Bullet's inertia of a compound shape: a solid box filling the bounding box of its children."""
    boxes = [_shape_aabb(sh) for sh in shapes]
    lo, hi = np.min([b[0] for b in boxes], axis=0), np.max([b[1] for b in boxes], axis=0)
    lx, ly, lz = (hi - lo) ** 2
    return tuple(float(v) for v in mass / 12.0 * np.array([ly + lz, lx + lz, lx + ly]))


def _make_shape(client: int, shapes: list[_Shape], color: Sequence[float]) -> tuple[int, int]:
    """One collision and one visual shape (compound when several primitives)."""
    types, radii, lengths, positions, orns = [], [], [], [], []
    for sh in shapes:
        if sh[0] == "capsule":
            _, r, length, pos, orn = sh
            types.append(p.GEOM_CAPSULE)
        else:
            _, r, pos = sh
            length, orn = 0.0, _IDENTITY
            types.append(p.GEOM_SPHERE)
        radii.append(r)
        lengths.append(length)
        positions.append(pos)
        orns.append(orn)
    col = p.createCollisionShapeArray(types, radii=radii, lengths=lengths, collisionFramePositions=positions,
                                      collisionFrameOrientations=orns, physicsClientId=client)
    vis = p.createVisualShapeArray(types, radii=radii, lengths=lengths, visualFramePositions=positions,
                                   visualFrameOrientations=orns, rgbaColors=[color] * len(types),
                                   physicsClientId=client)
    return col, vis


def _check_controllable(controllable: Sequence[int]) -> np.ndarray:
    ctrl = np.asarray(sorted(set(int(j) for j in controllable)), dtype=int)
    bad = [j for j in ctrl if not 0 <= j < NUM_JOINTS or j == FIXED_JOINT]
    if bad:
        raise ValueError(f"controllable joints {bad} are not revolute joints of the human "
                         f"(allowed: 0..{NUM_JOINTS - 1} except the fixed waist joint {FIXED_JOINT})")
    ctrl_set = set(ctrl.tolist())
    for j in set(range(NUM_JOINTS)) - ctrl_set - {FIXED_JOINT}:
        # a zero-mass link with a massive descendant swings freely instead of staying rigid
        below = sorted(k for k in ctrl_set if _is_ancestor(j, k))
        if below:
            raise ValueError(f"joint {j} ({JOINT_NAMES[j]}) is not controllable but the joints {below} below it "
                             "are; add it (use whole chains from the chest or hips, e.g. HEAD_JOINTS, "
                             "RIGHT_ARM_JOINTS)")
    return ctrl


def _is_ancestor(a: int, b: int) -> bool:
    """True when link ``a`` is a strict ancestor of link ``b``."""
    node = _PARENTS[b]
    while node >= 0:
        if node == a:
            return True
        node = _PARENTS[node]
    return False


def _link_filters(spec: HumanSpec, ctrl_set: set[int], fixed_base: bool) -> dict[int, tuple[int, int]]:
    """Collision group and mask of every link with a shape."""
    def static(j: int) -> bool:
        rigid_with = HEAD if j >= FIRST_FACE_LINK else j  # a face link is static iff the head is
        return not (rigid_with in ctrl_set and MASS_FRACTIONS.get(rigid_with, 0.0) > 0.0)

    filters = {BASE: _group_mask(_B, static=fixed_base)}
    for j in _link_shapes(spec):
        if j != BASE:
            filters[j] = _group_mask(_link_class(j), static=static(j))
    return filters


def _apply_filters(client: int, body: int, filters: Mapping[int, tuple[int, int]]) -> None:
    for link, (group, mask) in filters.items():
        p.setCollisionFilterGroupMask(body, link, group, mask, physicsClientId=client)


def human_spec(gender: str, face: Face | None = None) -> HumanSpec:
    """The gender's spec, with other face spheres if ``face`` is given (at least one)."""
    if gender not in SPECS:
        raise ValueError(f"unknown gender {gender!r}; allowed: {sorted(SPECS)}")
    if face is None:
        return SPECS[gender]
    if not face or any(len(sphere) != 2 or len(sphere[1]) != 3 or not sphere[0] > 0.0 for sphere in face):
        raise ValueError(f"a face is one or more spheres (radius > 0, (x, y, z) centre in the head frame), "
                         f"got {face!r}")
    return replace(SPECS[gender], face=tuple(face))


def build_human(client: int, gender: str, controllable: Sequence[int],
                base_pos: Sequence[float] | None = None,
                base_orn: Sequence[float] = _IDENTITY, fixed_base: bool = True, face: Face | None = None) -> int:
    """Create the person and return its body id.

    :param controllable: joints driven by the policy; they keep their mass. All other links get
        mass 0 and are rigid. Every joint's default velocity motor is disabled.
    :param base_pos: chest position; default: standing on z = 0 at the origin.
    :param fixed_base: static chest (mass 0). ``False`` gives it 0.1 m, e.g. to let a body settle.
    :param face: the face spheres (default: the gender's, ``SPECS[gender].face``), see ``human_spec``.
    """
    spec = human_spec(gender, face)
    ctrl = _check_controllable(controllable)
    ctrl_set = set(ctrl.tolist())
    if base_pos is None:
        base_pos = (0.0, 0.0, spec.spawn_z)
    shapes = {link: _make_shape(client, sh, _SKIN) for link, sh in _link_shapes(spec).items()}
    num_links, num_face = _num_links(spec), len(spec.face)
    masses = [spec.mass * MASS_FRACTIONS.get(j, 0.0) if j in ctrl_set else 0.0 for j in range(num_links)]
    col = [shapes[j][0] if j in shapes else -1 for j in range(num_links)]
    vis = [shapes[j][1] if j in shapes else -1 for j in range(num_links)]
    parents = list(_PARENTS) + [HEAD] * num_face
    body = p.createMultiBody(
        baseMass=0.0 if fixed_base else spec.mass * MASS_FRACTIONS[BASE],
        baseCollisionShapeIndex=shapes[BASE][0], baseVisualShapeIndex=shapes[BASE][1],
        basePosition=base_pos, baseOrientation=base_orn,
        linkMasses=masses, linkCollisionShapeIndices=col, linkVisualShapeIndices=vis,
        linkPositions=_joint_positions(spec), linkOrientations=[_IDENTITY] * num_links,
        linkInertialFramePositions=[(0.0, 0.0, 0.0)] * num_links,
        linkInertialFrameOrientations=[_IDENTITY] * num_links,
        linkParentIndices=[parent + 1 for parent in parents],
        linkJointTypes=[p.JOINT_REVOLUTE if j < NUM_JOINTS and j != FIXED_JOINT else p.JOINT_FIXED
                        for j in range(num_links)],
        linkJointAxis=list(JOINT_AXES) + [_Z] * num_face,
        # PyBullet numbers links depth-first unless told to keep this order: the face links (children
        # of the head) would take indices 24 and 25 and shift the waist and legs
        flags=p.URDF_USE_SELF_COLLISION | p.URDF_MAINTAIN_LINK_ORDER,
        physicsClientId=client)
    if masses[HEAD] > 0.0:  # the inertia of the whole (formerly compound) head, not of the cranium alone
        p.changeDynamics(body, HEAD, localInertiaDiagonal=_compound_inertia(masses[HEAD], _head_shapes(spec)),
                         physicsClientId=client)
    _apply_filters(client, body, _link_filters(spec, ctrl_set, fixed_base))
    # Disable every default velocity motor: they are the drive only for controllable joints (the
    # env's POSITION_CONTROL replaces them), and on zero-mass joints they cost ~15 us each per step.
    revolute = [j for j in range(NUM_JOINTS) if j != FIXED_JOINT]  # the face links' joints are fixed
    p.setJointMotorControlArray(body, revolute, p.VELOCITY_CONTROL, forces=[0.0] * len(revolute),
                                physicsClientId=client)
    return body


# --------------------------------------------------------------------------------------------
# Runtime wrapper
# --------------------------------------------------------------------------------------------


class Human:
    """A person in the scene: limits, pose, clamping, named points, parking.

    :param controllable: joints the policy drives (e.g. ``HEAD_JOINTS`` or ``RIGHT_ARM_JOINTS``).
    :param face: face spheres other than the gender's default (a task's, e.g. ``LIPS_FACE``).
    """

    def __init__(self, client: int, gender: str, controllable: Sequence[int],
                 base_pos: Sequence[float] | None = None, base_orn: Sequence[float] = _IDENTITY,
                 face: Face | None = None):
        self.client = client
        self.gender = gender
        self.controllable = _check_controllable(controllable)
        self.body = build_human(client, gender, self.controllable, base_pos, base_orn, face=face)
        self.spec = human_spec(gender, face)
        self._filters = _link_filters(self.spec, set(self.controllable.tolist()), fixed_base=True)
        #: the face spheres' links; the head's (cranium and face); all links (``p.getNumJoints``)
        self.face_links = face_links(self.spec)
        self.head_links = (HEAD,) + self.face_links
        self.num_links = _num_links(self.spec)
        self.base_lower = np.deg2rad(BASE_LOWER_DEG)
        self.base_upper = np.deg2rad(BASE_UPPER_DEG)
        self.limit_scale = 1.0
        self.all_lower = self.base_lower.copy()
        self.all_upper = self.base_upper.copy()
        self.lower = self.all_lower[self.controllable]
        self.upper = self.all_upper[self.controllable]
        self._joint_list = self.controllable.tolist()
        self._limit_list = list(zip(self.lower.tolist(), self.upper.tolist()))

    def set_limit_scale(self, s: float) -> None:
        """Multiply the arm, neck and head limits (of all joints) by ``s``; legs and waist stay."""
        if not s > 0.0:
            raise ValueError(f"limit_scale must be > 0, got {s}")
        self.limit_scale = float(s)
        factor = np.where(LIMIT_SCALED, self.limit_scale, 1.0)
        self.all_lower = self.base_lower * factor
        self.all_upper = self.base_upper * factor
        self.lower = self.all_lower[self.controllable]
        self.upper = self.all_upper[self.controllable]
        self._limit_list = list(zip(self.lower.tolist(), self.upper.tolist()))

    def set_pose(self, angles: Mapping[int, float] | np.ndarray) -> None:
        """Reset joints (zero velocity), clamped to the current limits.

        :param angles: ``{joint: angle}``, or an array aligned with ``controllable``, or an array
            of all 42 joints (the fixed joint's entry is ignored).
        """
        if isinstance(angles, Mapping):
            items = [(int(j), float(a)) for j, a in angles.items()]
        else:
            arr = np.asarray(angles, dtype=float)
            if arr.shape == (NUM_JOINTS,):
                items = [(j, a) for j, a in enumerate(arr) if j != FIXED_JOINT]
            elif arr.shape == self.controllable.shape:
                items = list(zip(self.controllable.tolist(), arr))
            else:
                raise ValueError(f"angles must have shape ({len(self.controllable)},) or ({NUM_JOINTS},), "
                                 f"got {arr.shape}")
        for j, a in items:
            if not 0 <= j < NUM_JOINTS or j == FIXED_JOINT:
                raise ValueError(f"joint {j} is not a revolute joint of the human")
            a = min(max(a, self.all_lower[j]), self.all_upper[j])
            p.resetJointState(self.body, j, a, 0.0, physicsClientId=self.client)

    def joint_angles(self, joints: Sequence[int] | None = None) -> np.ndarray:
        """Measured angles of ``joints`` (default: the controllable joints)."""
        idx = list(self.controllable if joints is None else joints)
        if not idx:  # e.g. a fully static person (robot-only variants)
            return np.zeros(0)
        states = p.getJointStates(self.body, idx, physicsClientId=self.client)
        return np.array([s[0] for s in states], dtype=float)

    def clamp_to_limits(self) -> np.ndarray:
        """Reset controllable joints that left their limits onto the limit, with zero velocity.

        Call after every sub-step (the stock engine has no multibody joint limits).
        :return: the controllable joint angles after clamping.
        """
        # plain Python on purpose: this runs after every sub-step, where NumPy's per-call cost on
        # 4-10 values would dominate
        if not self._joint_list:  # e.g. a fully static person (robot-only variants)
            return np.zeros(0)
        states = p.getJointStates(self.body, self._joint_list, physicsClientId=self.client)
        clamped = []
        for joint, state, (lower, upper) in zip(self._joint_list, states, self._limit_list):
            q = state[0]
            a = min(max(q, lower), upper)
            if a != q:
                p.resetJointState(self.body, joint, a, 0.0, physicsClientId=self.client)
            clamped.append(a)
        return np.array(clamped)

    def link_pose(self, link: int) -> tuple[np.ndarray, np.ndarray]:
        """World position and quaternion (x, y, z, w) of a link frame (``BASE`` = -1 for the chest)."""
        if link == BASE:
            pos, orn = p.getBasePositionAndOrientation(self.body, physicsClientId=self.client)
        else:
            state = p.getLinkState(self.body, link, computeForwardKinematics=True, physicsClientId=self.client)
            pos, orn = state[4], state[5]
        return np.array(pos), np.array(orn)

    def mouth_position(self) -> np.ndarray:
        """World position of the mouth target: head link frame composed with the gender's offset."""
        pos, orn = self.link_pose(HEAD)
        return np.array(p.multiplyTransforms(pos, orn, self.spec.mouth_offset, _IDENTITY)[0])

    def place(self, pos: Sequence[float], orn: Sequence[float] = _IDENTITY) -> None:
        """Move the whole (static-base) body so that the chest is at ``pos``/``orn``, awake."""
        p.resetBasePositionAndOrientation(self.body, pos, orn, physicsClientId=self.client)
        for state in (p.ACTIVATION_STATE_WAKE_UP, p.ACTIVATION_STATE_DISABLE_SLEEPING):
            p.changeDynamics(self.body, -1, activationState=state, physicsClientId=self.client)

    def park(self) -> None:
        """Move the body far away (``PARK_POS[gender]``), out of every contact.

        The body is put to sleep, so the solver skips it (a sleeping person costs a fifth of an
        awake one).
        """
        self.place(PARK_POS[self.gender])
        for state in (p.ACTIVATION_STATE_ENABLE_SLEEPING, p.ACTIVATION_STATE_SLEEP):
            p.changeDynamics(self.body, -1, activationState=state, physicsClientId=self.client)


# --------------------------------------------------------------------------------------------
# Bed Bathing wiping targets (section 5)
# --------------------------------------------------------------------------------------------

_TARGET_SPACING = 0.03
#: (length, radius) of the right upper arm and forearm capsules used for the wiping targets
WIPE_CAPSULES: dict[str, dict[str, tuple[float, float]]] = {
    g: {"upper_arm": s.upper_arm[::-1], "forearm": s.forearm[::-1]} for g, s in SPECS.items()
}


def _capsule_targets(length: float, radius: float) -> np.ndarray:
    n_rings = int(np.floor(length / _TARGET_SPACING))
    n_points = int(np.floor(2 * np.pi * radius / _TARGET_SPACING))
    z = -length * np.arange(1, n_rings + 1) / (n_rings + 1)
    theta = np.arange(n_points) * _TARGET_SPACING / radius
    zz, tt = np.meshgrid(z, theta, indexing="ij")
    return np.stack([-radius * np.sin(tt), -radius * np.cos(tt), zz], axis=-1).reshape(-1, 3)


def arm_surface_targets(gender: str) -> tuple[np.ndarray, np.ndarray]:
    """Wiping targets on the right upper arm (link 5 frame) and forearm (link 7 frame).

    Rings at axial positions L·k/(n+1) along −z, points every 0.03 m of arc, θ = 0 along −y and
    θ = π/2 along −x. Counts: male 81 + 48, female 56 + 35.
    """
    caps = WIPE_CAPSULES[gender]
    return _capsule_targets(*caps["upper_arm"]), _capsule_targets(*caps["forearm"])
