"""Robot descriptions as data: Sawyer, Jaco (j2s7s300), Baxter, PR2 and Panda.

Arm chains follow the robots' published joint tables (origins, axes,
limits, masses); collision shapes are primitives sized from the tables' collision column.
Bodies (pedestals, torsos) and grippers are our own primitive models.  Per-task data
(gripper openings, end-effector orientations, base offsets) follow
Assistive Gym's robot set-up (docs/environments.md).  Left arms of the two-armed
robots are mirror images of the right arm (:func:`mirror`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import NamedTuple, Sequence, TypeVar

import numpy as np

from humanaware_envs.bodies.urdf import (
    ZERO, Joint, Link, Shape, Vec3, bbox, box, cylinder, matrix_rpy, segment, sphere, split_moving_compounds,
    urdf_xml, write_urdf,
)

PI = math.pi
TASKS = ("feeding", "drinking", "bed_bathing")
UNBOUNDED = 1e10  # action limit of joints without limits (PR2 forearm and wrist roll)
T = TypeVar("T")
X: Vec3 = (1.0, 0.0, 0.0)
Y: Vec3 = (0.0, 1.0, 0.0)
Z: Vec3 = (0.0, 0.0, 1.0)


class Row(NamedTuple):
    """One row of a joint table: a joint and its child link."""

    joint: str
    type: str
    parent: str
    child: str
    xyz: Vec3 = ZERO
    rpy: Vec3 = ZERO
    axis: Vec3 = Z
    limits: tuple[float, float] | None = None
    effort: float = 0.0
    velocity: float = 0.0
    mass: float = 0.0
    shapes: tuple[Shape, ...] = ()

    def to_joint(self) -> Joint:
        lower, upper = self.limits if self.limits else (None, None)
        return Joint(self.joint, self.type, self.parent, self.child, self.xyz, self.rpy, self.axis,
                     lower, upper, self.effort, self.velocity)

    def to_link(self, rgba: tuple[float, float, float, float]) -> Link:
        return Link(self.child, self.mass, self.shapes, rgba)


@dataclass(frozen=True)
class ArmSpec:
    """One arm: its 7 joints, end-effector and tool links, gripper, and per-task settings."""

    joints: tuple[str, ...]
    ee_link: str  # end effector: IK target and velocity term
    tool_link: str  # the link the tool hangs from
    gripper_joints: tuple[str, ...]
    action_limits: tuple[tuple[float, float], ...]  # (lower, upper) per arm joint
    gripper_opening: dict[str, tuple[float, ...]]
    task_orientation: dict[str, Vec3]  # end-effector RPY used as IK target
    toc_base_offset: dict[str, Vec3]
    wheelchair_mounted: dict[str, bool]
    wheelchair_mount_offset: Vec3 | None = None  # base position relative to the wheelchair
    wheelchair_mount_yaw: float = 0.0
    tuck_pose: tuple[float, ...] | None = None  # angles when this arm is idle (two-armed robots)
    # where the placement search starts each candidate's IK (Assistive Gym's reset_joints: zeros, or the
    # tuck of two-armed robots); None: zeros
    home_pose: tuple[float, ...] | None = None


@dataclass(frozen=True)
class RobotSpec:
    """A robot: its link/joint tree, arms by side, and which arm each task uses."""

    name: str
    links: tuple[Link, ...]
    joints: tuple[Joint, ...]
    arms: dict[str, ArmSpec]
    task_arm: dict[str, str]


# ------------------------------------------------------------------------- table helpers
def _rename(name: str) -> str:
    for right, left in (("right_", "left_"), ("r_", "l_")):
        if name.startswith(right):
            return left + name[len(right):]
    return name


def mirror(rows: Sequence[Row], negated: Sequence[str] = ()) -> list[Row]:
    """The left arm of a right-arm table, mirrored in the body's xz-plane.

    Names get ``left_``/``l_`` prefixes, the mount (first row) is reflected, and the
    ``negated`` joints (whose angles change sign in the mirror image) get negated limits.
    The arm's own link frames stay as they are: the mirrored arm is the same arm.
    """
    left = []
    for i, row in enumerate(rows):
        xyz, rpy = row.xyz, row.rpy
        if i == 0:
            xyz, rpy = (xyz[0], -xyz[1], xyz[2]), (-rpy[0], rpy[1], -rpy[2])
        limits = row.limits
        if row.joint in negated and limits is not None:
            limits = (-limits[1], -limits[0])
        left.append(row._replace(joint=_rename(row.joint), parent=_rename(row.parent),
                                 child=_rename(row.child), xyz=xyz, rpy=rpy, limits=limits))
    return left


def mirror_pose(rows: Sequence[Row], pose: Sequence[float], negated: Sequence[str]) -> tuple[float, ...]:
    """The mirror image (see :func:`mirror`) of an arm pose given for ``rows``."""
    return tuple(-q if n in negated else q for n, q in zip(_movable(rows), pose))


def _movable(rows: Sequence[Row]) -> tuple[str, ...]:
    return tuple(r.joint for r in rows if r.type != "fixed")


def _arm(arm_rows: Sequence[Row], gripper_rows: Sequence[Row], ee: str, tool: str, **settings) -> ArmSpec:
    limits = tuple(r.limits or (-UNBOUNDED, UNBOUNDED) for r in arm_rows if r.type != "fixed")
    return ArmSpec(_movable(arm_rows), ee, tool, _movable(gripper_rows), limits, **settings)


def _two_arms(arm_rows: Sequence[Row], gripper_rows: Sequence[Row], ee: str, tool: str,
              negated: Sequence[str], tuck: tuple[float, ...], **settings) -> tuple[dict[str, ArmSpec], list[Row]]:
    """Right arm from the tables, left arm as its mirror image; returns (arms, all rows)."""
    left = mirror(list(arm_rows) + list(gripper_rows), negated)
    n = len(arm_rows)
    arms = {
        "right": _arm(arm_rows, gripper_rows, ee, tool, tuck_pose=tuck, home_pose=tuck, **settings),
        "left": _arm(left[:n], left[n:], _rename(ee), _rename(tool), tuck_pose=mirror_pose(arm_rows, tuck, negated),
                     home_pose=mirror_pose(arm_rows, tuck, negated), **settings),
    }
    return arms, list(arm_rows) + list(gripper_rows) + left


def _per_task(*values: T) -> dict[str, T]:
    """Feeding, Drinking and Bed Bathing values as a dict by task name."""
    return dict(zip(TASKS, values))


def _robot(name: str, root: Link, rows: Sequence[Row], arms: dict[str, ArmSpec],
           rgba: tuple[float, float, float, float]) -> RobotSpec:
    """Feeding and Drinking use the right arm, Bed Bathing the left (the same arm on one-armed robots).

    Moving links with several primitives are split into one link per primitive (fixed joints;
    see :func:`split_moving_compounds`), so the tables may give a link several shapes.
    """
    links, joints = split_moving_compounds((root,) + tuple(r.to_link(rgba) for r in rows),
                                           tuple(r.to_joint() for r in rows))
    return RobotSpec(name, links, joints, arms, _per_task("right", "right", "left"))


def _pedestal(bottom: float, top: float, radius: float) -> Shape:
    """A vertical column between heights ``bottom`` and ``top`` of the base frame."""
    return cylinder(radius, top - bottom, (0.0, 0.0, (top + bottom) / 2))


# Tasks where the end effector points like Sawyer's (also used for Baxter, and for Panda but in Feeding).
RETHINK_ORIENTATION = _per_task((PI / 2, 0.0, PI / 2), (0.0, -PI / 2, PI), (0.0, PI / 2, 0.0))
NOT_MOUNTED = _per_task(False, False, False)
SAWYER_HEIGHT = 0.975
BAXTER_HEIGHT = 0.925
SAWYER_TOC = _per_task((-0.1, 0.2, SAWYER_HEIGHT), (-0.1, 0.2, SAWYER_HEIGHT), (-0.2, 0.0, SAWYER_HEIGHT))

# ------------------------------------------------------------------------------- Sawyer
SAWYER_ARM = [
    Row("right_arm_mount", "fixed", "base", "right_arm_base_link", mass=2.0687,
        shapes=(cylinder(0.08, 0.24, (0, 0, 0.12)),)),
    Row("right_j0", "revolute", "right_arm_base_link", "right_l0", (0, 0, 0.08), ZERO, Z,
        (-3.0503, 3.0503), 80, 1.74, 5.3213, (sphere(0.07, (0.081, 0, 0.237)),)),
    Row("right_j1", "revolute", "right_l0", "right_l1", (0.081, 0.05, 0.237), (-1.571, 1.571, 0), Z,
        (-3.8183, 2.2824), 80, 1.328, 4.505, (sphere(0.07, (0, 0, 0.1225)),)),
    Row("right_j2", "revolute", "right_l1", "right_l2", (0, -0.14, 0.1425), (1.571, 0, 0), Z,
        (-3.0514, 3.0514), 40, 1.957, 1.7251, (cylinder(0.06, 0.35, (0, 0, 0.14)),)),
    Row("right_j3", "revolute", "right_l2", "right_l3", (0, -0.042, 0.26), (-1.571, 0, 0), Z,
        (-3.0514, 3.0514), 40, 1.957, 2.4743, (sphere(0.06, (0, -0.01, -0.12)),)),
    Row("right_j4", "revolute", "right_l3", "right_l4", (0, -0.125, -0.1265), (1.571, 0, 0), Z,
        (-2.9842, 2.9842), 9, 3.485, 1.0433, (cylinder(0.045, 0.36, (0, 0, 0.14)),)),
    Row("right_j5", "revolute", "right_l4", "right_l5", (0, 0.031, 0.275), (-1.571, 0, 0), Z,
        (-2.9842, 2.9842), 9, 3.485, 1.5343, (sphere(0.06, (0.01, 0, 0.09)),)),
    Row("right_j6", "revolute", "right_l5", "right_l6", (0, -0.11, 0.1053), (-1.571, -0.1745, 3.142), Z,
        (-4.7104, 4.7104), 9, 4.545, 0.3292, (cylinder(0.065, 0.05, (0, 0, -0.005)),)),
    Row("right_hand", "fixed", "right_l6", "right_hand", (0, 0, 0.0245), (0, 0, 1.571), mass=1e-8),
]
# Sawyer's head sits on the first arm link (its pan joint stays at 0 in the tasks).
SAWYER_HEAD = Row("head_pan", "fixed", "right_l0", "head", (0, 0, 0.2965), mass=1.5795,
                  shapes=(sphere(0.18, (0, 0, 0.08)),))


def _rethink_finger(side: float) -> tuple[Shape, ...]:
    return (box(0.01, 0.014, 0.11, (0, side * 0.0165, 0.065)),)


# Rethink electric gripper (Sawyer and Baxter): a bar across the hand, two sliding fingers
# (travel 0.025 so that the Drinking opening is reachable) and the tip frame.
RETHINK_GRIPPER = [
    Row("right_gripper_base", "fixed", "right_hand", "right_gripper_base", (0, 0, 0.025), mass=0.3,
        shapes=(cylinder(0.029, 0.1, rpy=(PI / 2, 0, 0)),)),
    Row("r_gripper_l_finger_joint", "prismatic", "right_gripper_base", "r_gripper_l_finger",
        (0, -0.0015, 0.02), ZERO, Y, (0.0, 0.025), 20, 5, 0.02, _rethink_finger(+1)),
    Row("r_gripper_r_finger_joint", "prismatic", "right_gripper_base", "r_gripper_r_finger",
        (0, 0.0015, 0.02), ZERO, Y, (-0.025, 0.0), 20, 5, 0.02, _rethink_finger(-1)),
    Row("right_endpoint", "fixed", "right_gripper_base", "right_gripper", (0, 0, 0.1327), mass=1e-4),
]
RETHINK_OPENING = _per_task((0.0, 0.0), (0.025, -0.025), (0.0125, -0.0125))


def _sawyer() -> RobotSpec:
    # Pedestal: the reference's column (r 0.18, from 0.61 m below to 0.01 m above the base
    # frame) continued by a thinner post down to the floor.
    root = Link("base", 0.0, (_pedestal(-0.61, 0.01, 0.18), _pedestal(-SAWYER_HEIGHT, -0.61, 0.1)))
    arm = _arm(SAWYER_ARM, RETHINK_GRIPPER, "right_gripper", "right_gripper_base",
               gripper_opening=RETHINK_OPENING, task_orientation=RETHINK_ORIENTATION,
               toc_base_offset=SAWYER_TOC,
               wheelchair_mounted=NOT_MOUNTED)
    rows = SAWYER_ARM + [SAWYER_HEAD] + RETHINK_GRIPPER
    return _robot("sawyer", root, rows, {"right": arm, "left": arm}, (0.55, 0.1, 0.1, 1.0))


# --------------------------------------------------------------------------------- Jaco
JACO_TURN = (-6.28318530718, 6.28318530718)  # "continuous" joints, with these limits in the table


def _jaco_joint(i: int, kind: str, xyz: Vec3, rpy: Vec3, limits: tuple[float, float], mass: float,
                shape: Shape) -> Row:
    """Row of arm joint ``i`` (1..7): link ``i - 1`` (or the base) -> link ``i``."""
    parent = "j2s7s300_link_base" if i == 1 else f"j2s7s300_link_{i - 1}"
    return Row(f"j2s7s300_joint_{i}", kind, parent, f"j2s7s300_link_{i}", xyz, rpy, Z, limits, 2000, 1, mass, (shape,))


# The table's collision meshes have no sizes: capsules along each segment instead.
JACO_ARM = [
    Row("j2s7s300_joint_base", "fixed", "root", "j2s7s300_link_base", mass=0.46784,
        shapes=(cylinder(0.045, 0.15, (0, 0, 0.075)),)),
    _jaco_joint(1, "continuous", (0, 0, 0.1568), (0, 3.142, 0), JACO_TURN, 0.7477,
                segment((0, 0, -0.03), (0, 0.0016, -0.1187), 0.045)),
    _jaco_joint(2, "revolute", (0, 0.0016, -0.1187), (-1.571, 0, 3.142), (0.820304748437, 5.46288055874), 0.8447,
                segment(ZERO, (0, -0.205, 0), 0.045)),
    _jaco_joint(3, "continuous", (0, -0.205, 0), (-1.571, 0, 0), JACO_TURN, 0.8447,
                segment(ZERO, (0, 0, -0.205), 0.045)),
    _jaco_joint(4, "revolute", (0, 0, -0.205), (1.571, 0, 3.142), (0.523598775598, 5.75958653158), 0.6763,
                segment(ZERO, (0, 0.2073, -0.0114), 0.04)),
    _jaco_joint(5, "continuous", (0, 0.2073, -0.0114), (-1.571, 0, 3.142), JACO_TURN, 0.463,
                segment(ZERO, (0, 0, -0.1037), 0.035)),
    _jaco_joint(6, "revolute", (0, 0, -0.1037), (1.571, 0, 3.142), (1.1344640138, 5.14872129338), 0.463,
                segment(ZERO, (0, 0.1037, 0), 0.035)),
    _jaco_joint(7, "continuous", (0, 0.1037, 0), (-1.571, 0, 3.142), JACO_TURN, 0.99,
                segment((0, 0, -0.01), (0, 0, -0.085), 0.045)),  # hand
]


def _jaco_finger(index: int, angle: float) -> Row:
    """A finger on the rim of the hand at ``angle`` about the hand axis; positive angles close it.

    Joint frame: x along the finger (forwards, i.e. hand -z, tilted 0.4 rad outwards), z tangent
    to the rim, so that a positive rotation swings the finger towards the hand axis.
    """
    radial = np.array([math.cos(angle), math.sin(angle), 0.0])
    tangent = np.array([-math.sin(angle), math.cos(angle), 0.0])
    along = math.sin(0.4) * radial - math.cos(0.4) * np.array(Z)
    rpy = matrix_rpy(np.column_stack([along, np.cross(tangent, along), tangent]))
    origin = (0.03 * radial[0], 0.03 * radial[1], -0.115)
    return Row(f"j2s7s300_joint_finger_{index}", "revolute", "j2s7s300_link_7", f"j2s7s300_link_finger_{index}",
               origin, rpy, Z, (0.0, 1.51), 2, 1, 0.03, (segment((0.01, 0, 0), (0.07, 0, 0), 0.01),))


JACO_HAND = [
    Row("j2s7s300_joint_end_effector", "fixed", "j2s7s300_link_7", "j2s7s300_end_effector",
        (0, 0, -0.16), (3.142, 0, 0), mass=0.001),
] + [_jaco_finger(i + 1, a) for i, a in enumerate((PI / 2, -PI / 2 + 0.9, -PI / 2 - 0.9))]


def _jaco() -> RobotSpec:
    arm = _arm(JACO_ARM, JACO_HAND, "j2s7s300_end_effector", "j2s7s300_end_effector",
               gripper_opening=_per_task((1.33,) * 3, (0.63,) * 3, (1.1,) * 3),
               task_orientation=_per_task((PI / 2, 0.0, PI / 2), (0.0, PI / 2, 0.0), (0.0, PI / 2, 0.0)),
               toc_base_offset=_per_task((-0.35, -0.3, 0.3), (-0.35, -0.3, 0.3), (-0.05, 1.05, 0.6)),
               wheelchair_mounted=_per_task(True, True, False),
               wheelchair_mount_offset=(-0.35, -0.3, 0.3), wheelchair_mount_yaw=-PI / 2)
    return _robot("jaco", Link("root"), JACO_ARM + JACO_HAND, {"right": arm, "left": arm}, (0.15, 0.15, 0.15, 1.0))


# ------------------------------------------------------------------------------- Baxter
BAXTER_SHOULDER = dict(effort=50.0, velocity=1.5)
BAXTER_WRIST = dict(effort=15.0, velocity=4.0)
# The table's collision cylinders cover the joint housings; the second cylinders of the upper
# elbow and upper forearm cover the segments in between.
BAXTER_ARM = [
    Row("right_torso_arm_mount", "fixed", "torso", "right_arm_mount", (0.02465, -0.2196, 0.1186), (0, 0, -0.7854),
        mass=0.0001),
    Row("right_s0", "revolute", "right_arm_mount", "right_upper_shoulder", (0.0557, 0, 0.01104), ZERO, Z,
        (-1.70167993878, 1.70167993878), mass=5.70044, shapes=(cylinder(0.06, 0.2722, (0, 0, 0.1361)),),
        **BAXTER_SHOULDER),
    Row("right_s1", "revolute", "right_upper_shoulder", "right_lower_shoulder", (0.069, 0, 0.2703), (-1.571, 0, 0), Z,
        (-2.147, 1.047), mass=3.22698, shapes=(cylinder(0.06, 0.12),), **BAXTER_SHOULDER),
    Row("right_e0", "revolute", "right_lower_shoulder", "right_upper_elbow", (0.102, 0, 0), (1.571, 0, 1.571), Z,
        (-3.05417993878, 3.05417993878), mass=4.31272,
        shapes=(cylinder(0.06, 0.107, (0, 0, -0.0535)), cylinder(0.06, 0.273, (0, 0, 0.1415))), **BAXTER_SHOULDER),
    Row("right_e1", "revolute", "right_upper_elbow", "right_lower_elbow", (0.069, 0, 0.2624), (-1.571, -1.571, 0), Z,
        (-0.05, 2.618), mass=2.07206, shapes=(cylinder(0.06, 0.10),), **BAXTER_SHOULDER),
    Row("right_w0", "revolute", "right_lower_elbow", "right_upper_forearm", (0.1036, 0, 0), (1.571, 0, 1.571), Z,
        (-3.059, 3.059), mass=2.24665,
        shapes=(cylinder(0.06, 0.088, (0, 0, -0.044)), cylinder(0.06, 0.272, (0, 0, 0.1204))), **BAXTER_WRIST),
    Row("right_w1", "revolute", "right_upper_forearm", "right_lower_forearm", (0.01, 0, 0.2707), (-1.571, -1.571, 0), Z,
        (-1.57079632679, 2.094), mass=1.60979, shapes=(cylinder(0.06, 0.10),), **BAXTER_WRIST),
    Row("right_w2", "revolute", "right_lower_forearm", "right_wrist", (0.116, 0, 0), (1.571, 0, 1.571), Z,
        (-3.059, 3.059), mass=0.35093, shapes=(cylinder(0.06, 0.165),), **BAXTER_WRIST),
    Row("right_hand", "fixed", "right_wrist", "right_hand", (0, 0, 0.1135), mass=0.19125,
        shapes=(cylinder(0.04, 0.0464, (0, 0, -0.0232)),)),
]
BAXTER_NEGATED = ("right_s0", "right_e0", "right_w0", "right_w2")  # roll joints: angles flip in the mirror
BAXTER_TUCK = (0.8, -2.0, -3.0, 2.6, 0.0, 0.5, 0.0)  # right arm folded beside the torso


def _baxter() -> RobotSpec:
    torso = Row("torso_t0", "fixed", "base", "torso", mass=35.336455, shapes=(
        box(0.30, 0.34, 0.95, (-0.04, 0, 0.2)),  # torso column, z from -0.275 to 0.675
        _pedestal(-BAXTER_HEIGHT, -0.275, 0.13),
        sphere(0.2, (0.05, 0, 0.75)),  # head and screen
    ))
    arms, rows = _two_arms(
        BAXTER_ARM, RETHINK_GRIPPER, "right_gripper", "right_gripper_base", BAXTER_NEGATED, BAXTER_TUCK,
        gripper_opening=RETHINK_OPENING, task_orientation=RETHINK_ORIENTATION,
        toc_base_offset=_per_task((0.0, 0.2, BAXTER_HEIGHT), (0.0, 0.2, BAXTER_HEIGHT), (-0.2, 0.0, BAXTER_HEIGHT)),
        wheelchair_mounted=NOT_MOUNTED)
    return _robot("baxter", Link("base"), [torso] + rows, arms, (0.5, 0.12, 0.12, 1.0))


# ---------------------------------------------------------------------------------- PR2
PR2_ARM = [
    Row("r_shoulder_pan_joint", "revolute", "torso_lift_link", "r_shoulder_pan_link", (0, -0.188, 0), ZERO, Z,
        (-2.2853981634, 0.714601836603), 30, 2.088, 25.799322,
        (bbox((-0.127, -0.1269, -0.4913), (0.2287, 0.127, 0.142)),)),
    Row("r_shoulder_lift_joint", "revolute", "r_shoulder_pan_link", "r_shoulder_lift_link", (0.1, 0, 0), ZERO, Y,
        (-0.5236, 1.3963), 30, 2.082, 2.74988, (bbox((-0.1269, -0.0767, -0.1266), (0.1215, 0.07608, 0.1274)),)),
    Row("r_upper_arm_roll_joint", "revolute", "r_shoulder_lift_link", "r_upper_arm_roll_link", ZERO, ZERO, X,
        (-3.9, 0.8), 30, 3.27, 0.1, (bbox((0.1189, -0.07218, -0.07218), (0.1404, 0.07218, 0.07218), "cylinder", 0),)),
    Row("r_upper_arm_joint", "fixed", "r_upper_arm_roll_link", "r_upper_arm_link", mass=6.01769,
        shapes=(bbox((-0.05224, -0.07695, -0.086), (0.4837, 0.07561, 0.08255), "capsule", 0),)),
    Row("r_elbow_flex_joint", "revolute", "r_upper_arm_link", "r_elbow_flex_link", (0.4, 0, 0), ZERO, Y,
        (-2.3213, 0.0), 30, 3.3, 1.90327, (bbox((-0.0803, -0.04697, -0.07999), (0.09251, 0.04586, 0.08016)),)),
    Row("r_forearm_roll_joint", "continuous", "r_elbow_flex_link", "r_forearm_roll_link", ZERO, ZERO, X,
        None, 30, 3.6, 0.1, (bbox((-0.0245, -0.04116, -0.04101), (0.1065, 0.04107, 0.04099), "cylinder", 0),)),
    Row("r_forearm_joint", "fixed", "r_forearm_roll_link", "r_forearm_link", mass=2.57968,
        shapes=(bbox((0.09454, -0.0596, -0.05391), (0.3572, 0.05999, 0.06589), "capsule", 0),)),
    Row("r_wrist_flex_joint", "revolute", "r_forearm_link", "r_wrist_flex_link", (0.321, 0, 0), ZERO, Y,
        (-2.18, 0.0), 10, 3.078, 0.61402, (bbox((-0.03701, -0.02133, -0.04051), (0.02754, 0.02124, 0.03742)),)),
    Row("r_wrist_roll_joint", "continuous", "r_wrist_flex_link", "r_wrist_roll_link", ZERO, ZERO, X,
        None, 10, 3.6, 0.1, (bbox((0.0248, -0.0189, -0.01908), (0.0417, 0.0189, 0.01889)),)),
    Row("r_gripper_palm_joint", "fixed", "r_wrist_roll_link", "r_gripper_palm_link", mass=0.58007,
        shapes=(bbox((0.02945, -0.05027, -0.02423), (0.1254, 0.05064, 0.02424)),)),
]
PR2_NEGATED = ("r_shoulder_pan_joint", "r_upper_arm_roll_joint", "r_forearm_roll_joint", "r_wrist_roll_joint")
PR2_TUCK = (-0.3, 1.25, -1.57, -2.3, 0.0, -1.0, 0.0)  # right forearm folded in front of its half of the torso


def _pr2_finger(side: int) -> list[Row]:
    """A gripper finger (side +1: left, -1: right) and its tip; positive angles open both."""
    s = "l" if side > 0 else "r"
    finger, tip = f"r_gripper_{s}_finger_link", f"r_gripper_{s}_finger_tip_link"
    return [
        Row(f"r_gripper_{s}_finger_joint", "revolute", "r_gripper_palm_link", finger, (0.07691, side * 0.01, 0),
            ZERO, (0, 0, side), (0.0, 0.548), 1000, 0.5, 0.17, (box(0.09, 0.02, 0.025, (0.045, side * 0.005, 0)),)),
        Row(f"r_gripper_{s}_finger_tip_joint", "revolute", finger, tip, (0.09137, side * 0.00495, 0),
            ZERO, (0, 0, -side), (0.0, 0.548), 1000, 0.5, 0.044, (box(0.04, 0.01, 0.02, (0.02, -side * 0.007, 0)),)),
    ]


# Base offsets of the placement search (candidates: (-0.85, -0.4, 0) + offset + (U(-0.5, 0),
# U(-0.5, 0.5), 0), yaw U(±30°)). Our PR2 (the reference's arm chain on a 0.67 m box base whose
# corners reach 0.46 m from its centre at 30° yaw) reaches the Feeding start pose and the mouth
# together only from base x > -0.95 m and clears the wheelchair only from x < -0.78 m: a band
# much thinner than the region's 0.5 m depth, so at most ~12 % of the Feeding candidates are
# valid wherever the region sits (9 % with the reference's (0.1, 0.2, 0)); the offsets below
# centre the region on the band. Drinking keeps the reference's offset (22 %, no better one);
# Bed Bathing moves the region towards the head end of the bed (46 % -> 59 %).
PR2_TOC = _per_task((0.2, 0.3, 0.0), (0.2, 0.2, 0.0), (-0.15, 0.35, 0.0))

PR2_GRIPPER = [
    Row("r_gripper_tool_joint", "fixed", "r_gripper_palm_link", "r_gripper_tool_frame", (0.18, 0, 0), mass=1e-4),
] + _pr2_finger(+1) + _pr2_finger(-1)


def _pr2() -> RobotSpec:
    body = [
        Row("base_footprint_joint", "fixed", "base_footprint", "base_link", (0, 0, 0.051), mass=116.0,
            shapes=(bbox((-0.3341, -0.3341, 0), (0.3341, 0.3341, 0.6562)),)),
        Row("torso_lift_joint", "fixed", "base_link", "torso_lift_link", (-0.05, 0, 1.07), mass=36.248046,
            shapes=(bbox((-0.2877, -0.2636, -0.506), (0.1116, 0.2636, 0.314)),)),
    ]
    arms, rows = _two_arms(
        PR2_ARM, PR2_GRIPPER, "r_gripper_tool_frame", "r_gripper_tool_frame", PR2_NEGATED, PR2_TUCK,
        gripper_opening=_per_task((0.03,) * 4, (0.45,) * 4, (0.2,) * 4),
        task_orientation=_per_task((PI / 2, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
        toc_base_offset=PR2_TOC,
        wheelchair_mounted=NOT_MOUNTED)
    return _robot("pr2", Link("base_footprint"), body + rows, arms, (0.75, 0.75, 0.75, 1.0))


# -------------------------------------------------------------------------------- Panda
# Panda is not in the reference simulator: it stands on Sawyer's pedestal and its hand frame has
# Sawyer's convention (z forwards, fingers sliding along y). Its arm is much shorter (0.86 m from
# the shoulder, Sawyer's 1.26 m), so from Sawyer's base offsets no placement candidate reaches the
# start poses (Feeding: best error ~27 cm). Its offsets put the search region next to the
# wheelchair and the bed, where the arm reaches both the start pose and the mouth. In Feeding the
# hand is turned half a turn about its approach axis from Sawyer's orientation (the same grasp
# for the symmetric gripper; the tool is placed upright along the approach axis either way): its
# IK converges more often within joint 7's limits (22 % valid candidates instead of 17 %).
# Valid candidates: about 22 % (Feeding), 30 % (Drinking), 42 % (Bed Bathing).
PANDA_TOC = _per_task((0.45, 0.3, SAWYER_HEIGHT), (0.45, 0.2, SAWYER_HEIGHT), (0.05, 0.55, SAWYER_HEIGHT))
PANDA_ORIENTATION = {**RETHINK_ORIENTATION, "feeding": (-PI / 2, 0.0, -PI / 2)}
# Home for the placement search: Panda's ready pose. Zeros (Sawyer's home) holds joint 4 at its limit with
# the arm stretched, where the IK stays: no placement from it reached the mouth (scripted feeder 0 of 20).
PANDA_READY = (0.0, -PI / 4, 0.0, -3 * PI / 4, 0.0, PI / 2, PI / 4)
PANDA_BIG = dict(effort=87, velocity=2.3925)
PANDA_SMALL = dict(effort=12, velocity=2.871)
PANDA_ARM = [
    Row("panda_joint1", "revolute", "panda_link0", "panda_link1", (0, 0, 0.333), ZERO, Z, (-2.9671, 2.9671),
        mass=2.74, shapes=(bbox((-0.05499, -0.1294, -0.192), (0.05516, 0.05519, 0.05497)),), **PANDA_BIG),
    Row("panda_joint2", "revolute", "panda_link1", "panda_link2", ZERO, (-1.571, 0, 0), Z, (-1.8326, 1.8326),
        mass=2.74, shapes=(bbox((-0.05515, -0.194, -0.0551), (0.05498, 0.05522, 0.1295)),), **PANDA_BIG),
    Row("panda_joint3", "revolute", "panda_link2", "panda_link3", (0, -0.316, 0), (1.571, 0, 0), Z, (-2.9671, 2.9671),
        mass=2.38, shapes=(bbox((-0.05465, -0.05492, -0.121), (0.1376, 0.1112, 0.05516)),), **PANDA_BIG),
    Row("panda_joint4", "revolute", "panda_link3", "panda_link4", (0.0825, 0, 0), (1.571, 0, 0), Z, (-3.1416, 0.0873),
        mass=2.38, shapes=(bbox((-0.1376, -0.05515, -0.05521), (0.05514, 0.124, 0.1111)),), **PANDA_BIG),
    Row("panda_joint5", "revolute", "panda_link4", "panda_link5", (-0.0825, 0.384, 0), (-1.571, 0, 0), Z,
        (-2.9671, 2.9671), mass=2.74, shapes=(bbox((-0.05502, -0.05513, -0.2646), (0.05508, 0.1299, 0.05217)),),
        **PANDA_SMALL),
    Row("panda_joint6", "revolute", "panda_link5", "panda_link6", ZERO, (1.571, 0, 0), Z, (-0.0873, 3.8223),
        mass=1.55, shapes=(bbox((-0.04801, -0.05139, -0.04399), (0.1322, 0.08168, 0.05631)),), **PANDA_SMALL),
    Row("panda_joint7", "revolute", "panda_link6", "panda_link7", (0.088, 0, 0), (1.571, 0, 0), Z, (-2.9671, 2.9671),
        mass=0.54, shapes=(bbox((-0.04403, -0.04403, 0.05199), (0.08131, 0.08119, 0.1068)),), **PANDA_SMALL),
    Row("panda_joint8", "fixed", "panda_link7", "panda_link8", (0, 0, 0.107)),
]


def _panda_finger(name: str, side: int) -> Row:
    return Row(f"panda_finger_joint{1 if side > 0 else 2}", "prismatic", "panda_hand", name, (0, 0, 0.0584),
               ZERO, (0, side, 0), (0.0, 0.04), 20, 0.2, 0.015, (box(0.02, 0.012, 0.05, (0, side * 0.006, 0.025)),))


PANDA_HAND = [
    Row("panda_hand_joint", "fixed", "panda_link8", "panda_hand", ZERO, (0, 0, -0.7854), mass=0.73,
        shapes=(bbox((-0.03164, -0.104, -0.02592), (0.03162, 0.1004, 0.06596)),)),
    _panda_finger("panda_leftfinger", +1),
    _panda_finger("panda_rightfinger", -1),
    Row("panda_grasptarget_hand", "fixed", "panda_hand", "panda_grasptarget", (0, 0, 0.1034), mass=1e-4),
]


def _panda() -> RobotSpec:
    root = Link("panda_link0", 0.0, (_pedestal(0.0, 0.14, 0.1), _pedestal(-SAWYER_HEIGHT, 0.0, 0.12)))
    arm = _arm(PANDA_ARM, PANDA_HAND, "panda_grasptarget", "panda_hand",
               gripper_opening=_per_task((0.0, 0.0), (0.025, 0.025), (0.0125, 0.0125)),
               task_orientation=PANDA_ORIENTATION,
               toc_base_offset=PANDA_TOC,
               wheelchair_mounted=NOT_MOUNTED,
               home_pose=PANDA_READY)
    return _robot("panda", root, PANDA_ARM + PANDA_HAND, {"right": arm, "left": arm}, (0.9, 0.9, 0.9, 1.0))


# ------------------------------------------------------------------------------ registry
ROBOTS: dict[str, RobotSpec] = {spec.name: spec for spec in (_sawyer(), _jaco(), _baxter(), _pr2(), _panda())}


def robot_spec(name: str) -> RobotSpec:
    """The spec of a robot by name; ValueError naming the valid robots otherwise."""
    try:
        return ROBOTS[name]
    except KeyError:
        raise ValueError(f"unknown robot {name!r}; valid robots: {list(ROBOTS)}") from None


@lru_cache(maxsize=None)
def _urdf_text(name: str) -> str:
    spec = robot_spec(name)
    return urdf_xml(name, spec.links, spec.joints)


def robot_urdf_path(name: str) -> Path:
    """Path of the robot's generated URDF (written to the cache on first use)."""
    return write_urdf(name, _urdf_text(name))
