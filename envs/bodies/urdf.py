"""A small URDF generator for bodies built from primitive shapes.

Links carry boxes, cylinders, spheres and capsules; each shape is written as both a
visual and a collision element, and the link's ``<inertial>`` is computed from the
shapes (solid bodies, the link mass shared by volume).  Files are cached by content
hash so that every process loads the same file without rewriting it.

:func:`split_moving_compounds` gives every moving link a single collision primitive: in stock
PyBullet (3.2.7) a moving link whose collision shape is a compound (several primitives) makes
contact results depend on the simulation's history, so a re-run episode drifts.
"""
from __future__ import annotations

import hashlib
import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

Vec3 = tuple[float, float, float]
ZERO: Vec3 = (0.0, 0.0, 0.0)

SHAPE_SIZES = {"box": 3, "cylinder": 2, "sphere": 1, "capsule": 2}
JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed")
MASSLESS_MASS = 1e-3  # kg given to links whose table mass is 0
MIN_INERTIA = 1e-7  # kg m^2 floor on each principal moment
FRAME_RADIUS = 0.01  # m: links without shapes get the inertia of a sphere this size
CACHE_DIR = Path(tempfile.gettempdir()) / "humanaware_envs_urdf"


@dataclass(frozen=True)
class Shape:
    """A primitive in its link's frame.

    ``size``: box (x, y, z); cylinder and capsule (radius, length along the shape's z,
    the capsule's length excluding its end caps); sphere (radius,).
    """

    kind: str
    size: tuple[float, ...]
    xyz: Vec3 = ZERO
    rpy: Vec3 = ZERO

    def __post_init__(self) -> None:
        if self.kind not in SHAPE_SIZES:
            raise ValueError(f"unknown shape kind {self.kind!r}; valid kinds: {list(SHAPE_SIZES)}")
        if len(self.size) != SHAPE_SIZES[self.kind] or min(self.size) < 0:
            raise ValueError(f"{self.kind} needs {SHAPE_SIZES[self.kind]} non-negative sizes, got {self.size}")

    @property
    def volume(self) -> float:
        if self.kind == "box":
            return float(np.prod(self.size))
        r = self.size[0]
        sphere = 4.0 / 3.0 * math.pi * r**3
        if self.kind == "sphere":
            return sphere
        cylinder = math.pi * r**2 * self.size[1]
        return cylinder + (sphere if self.kind == "capsule" else 0.0)

    def inertia(self, mass: float) -> np.ndarray:
        """Inertia tensor about the shape's centre, in the shape's own frame."""
        if self.kind == "box":
            x, y, z = self.size
            return mass / 12.0 * np.diag([y * y + z * z, x * x + z * z, x * x + y * y])
        r = self.size[0]
        if self.kind == "sphere":
            return np.eye(3) * 0.4 * mass * r * r
        h = self.size[1]
        if self.kind == "cylinder":
            side = mass * (3 * r * r + h * h) / 12.0
            return np.diag([side, side, 0.5 * mass * r * r])
        volume = self.volume
        m_cyl = mass * math.pi * r * r * h / volume
        m_caps = mass - m_cyl
        side = m_cyl * (h * h / 12.0 + r * r / 4.0) + m_caps * (0.4 * r * r + h * h / 4.0 + 3.0 * h * r / 8.0)
        return np.diag([side, side, 0.5 * m_cyl * r * r + 0.4 * m_caps * r * r])

    def geometry_xml(self) -> str:
        if self.kind == "box":
            return f'<box size="{_fmt(self.size)}"/>'
        if self.kind == "sphere":
            return f'<sphere radius="{_num(self.size[0])}"/>'
        return f'<{self.kind} radius="{_num(self.size[0])}" length="{_num(self.size[1])}"/>'


@dataclass(frozen=True)
class Link:
    """A rigid link: mass (kg), primitive shapes (collision = visual), colour."""

    name: str
    mass: float = 0.0
    shapes: tuple[Shape, ...] = ()
    rgba: tuple[float, float, float, float] = (0.6, 0.6, 0.6, 1.0)


@dataclass(frozen=True)
class Joint:
    """A URDF joint; ``lower``/``upper`` are required for revolute and prismatic joints."""

    name: str
    type: str
    parent: str
    child: str
    xyz: Vec3 = ZERO
    rpy: Vec3 = ZERO
    axis: Vec3 = (0.0, 0.0, 1.0)
    lower: float | None = None
    upper: float | None = None
    effort: float = 0.0
    velocity: float = 0.0

    def __post_init__(self) -> None:
        if self.type not in JOINT_TYPES:
            raise ValueError(f"joint {self.name!r}: unknown type {self.type!r}; valid types: {list(JOINT_TYPES)}")
        if self.type in ("revolute", "prismatic") and (self.lower is None or self.upper is None):
            raise ValueError(f"joint {self.name!r}: a {self.type} joint needs lower and upper limits")


# --------------------------------------------------------------------- geometry helpers
def rpy_matrix(rpy: Sequence[float]) -> np.ndarray:
    """Rotation matrix of URDF roll-pitch-yaw (fixed axes x, y, z): Rz(yaw) Ry(pitch) Rx(roll)."""
    (cr, cp, cy), (sr, sp, sy) = np.cos(rpy), np.sin(rpy)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def matrix_rpy(rotation: np.ndarray) -> Vec3:
    """URDF roll-pitch-yaw of a rotation matrix (inverse of :func:`rpy_matrix`)."""
    pitch = math.atan2(-rotation[2, 0], math.hypot(rotation[0, 0], rotation[1, 0]))
    if math.isclose(abs(pitch), math.pi / 2, abs_tol=1e-9):  # gimbal lock: put it all in roll
        return (math.atan2(rotation[0, 1], rotation[1, 1]) * (1 if pitch > 0 else -1), pitch, 0.0)
    return (math.atan2(rotation[2, 1], rotation[2, 2]), pitch, math.atan2(rotation[1, 0], rotation[0, 0]))


def box(sx: float, sy: float, sz: float, xyz: Vec3 = ZERO, rpy: Vec3 = ZERO) -> Shape:
    return Shape("box", (sx, sy, sz), xyz, rpy)


def cylinder(radius: float, length: float, xyz: Vec3 = ZERO, rpy: Vec3 = ZERO) -> Shape:
    return Shape("cylinder", (radius, length), xyz, rpy)


def sphere(radius: float, xyz: Vec3 = ZERO) -> Shape:
    return Shape("sphere", (radius,), xyz)


def capsule(radius: float, length: float, xyz: Vec3 = ZERO, rpy: Vec3 = ZERO) -> Shape:
    return Shape("capsule", (radius, length), xyz, rpy)


def segment(start: Sequence[float], end: Sequence[float], radius: float) -> Shape:
    """A capsule whose end-cap centres are ``start`` and ``end``."""
    a, b = np.asarray(start, float), np.asarray(end, float)
    axis = b - a
    length = float(np.linalg.norm(axis))
    z = axis / length
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    rotation = np.column_stack([x, np.cross(z, x), z])
    return capsule(radius, length, tuple((a + b) / 2), matrix_rpy(rotation))


def bbox(lower: Sequence[float], upper: Sequence[float], kind: str = "box", axis: int = 2) -> Shape:
    """A primitive filling an axis-aligned bounding box.

    Boxes fill it exactly; cylinders and capsules run along ``axis`` (0, 1, 2 = x, y, z) with
    the larger half-width of the other two axes as radius (a capsule's caps stay inside).
    """
    lo, hi = np.asarray(lower, float), np.asarray(upper, float)
    centre, extent = tuple((lo + hi) / 2), hi - lo
    if kind == "box":
        return box(*extent, xyz=centre)
    radius = float(max(np.delete(extent, axis)) / 2)
    length = float(extent[axis]) - (2 * radius if kind == "capsule" else 0.0)
    rpy = {0: (0.0, math.pi / 2, 0.0), 1: (math.pi / 2, 0.0, 0.0), 2: ZERO}[axis]
    return Shape(kind, (radius, max(length, 0.0)), centre, rpy)


# ------------------------------------------------------------------------------- inertia
def link_inertial(link: Link) -> tuple[float, np.ndarray, np.ndarray]:
    """(mass, centre of mass, inertia tensor about it) in the link frame."""
    mass = link.mass if link.mass > 0 else MASSLESS_MASS
    if not link.shapes:
        return mass, np.zeros(3), np.eye(3) * max(0.4 * mass * FRAME_RADIUS**2, MIN_INERTIA)
    volumes = np.array([s.volume for s in link.shapes])
    weights = volumes / volumes.sum() if volumes.sum() > 0 else np.full(len(volumes), 1 / len(volumes))
    centres = np.array([s.xyz for s in link.shapes], float)
    com = weights @ centres
    tensor = np.zeros((3, 3))
    for shape, w, c in zip(link.shapes, weights, centres):
        m, rotation, d = mass * w, rpy_matrix(shape.rpy), c - com
        tensor += rotation @ shape.inertia(m) @ rotation.T + m * (d @ d * np.eye(3) - np.outer(d, d))
    tensor[np.diag_indices(3)] = np.maximum(np.diag(tensor), MIN_INERTIA)
    return mass, com, tensor


# ------------------------------------------------------------------- one primitive per link
def moving_links(links: Sequence[Link], joints: Sequence[Joint]) -> set[str]:
    """Names of the links downstream of a non-fixed joint (they move relative to the root)."""
    _check_tree(links, joints)
    by_child = {j.child: j for j in joints}
    moving: dict[str, bool] = {}

    def is_moving(name: str) -> bool:
        if name not in moving:
            joint = by_child.get(name)
            moving[name] = joint is not None and (joint.type != "fixed" or is_moving(joint.parent))
        return moving[name]

    return {link.name for link in links if is_moving(link.name)}


def split_moving_compounds(links: Sequence[Link], joints: Sequence[Joint]
                           ) -> tuple[tuple[Link, ...], tuple[Joint, ...]]:
    """The same tree with at most one collision primitive on every moving link.

    A moving link with several shapes keeps the first; every further shape becomes a child link
    ``<link>_part<k>`` on a fixed joint at the shape's pose, holding the shape at its origin and
    the shape's share of the link mass (by volume, as in :func:`link_inertial`), so the rigid
    group has the link's mass, centre of mass and inertia.  Links that do not move (the root and
    links fixed to it) may keep compound shapes: static compounds are deterministic.
    """
    moving = moving_links(links, joints)
    new_links: list[Link] = []
    parts: dict[str, list[tuple[Link, Joint]]] = {}
    for link in links:
        if link.name not in moving or len(link.shapes) <= 1:
            new_links.append(link)
            continue
        volumes = np.array([s.volume for s in link.shapes])
        shares = volumes / volumes.sum() if volumes.sum() > 0 else np.full(len(volumes), 1 / len(volumes))
        masses = [float(link.mass * w) for w in shares]
        new_links.append(Link(link.name, masses[0], link.shapes[:1], link.rgba))
        for k, (shape, mass) in enumerate(zip(link.shapes[1:], masses[1:]), start=1):
            part = Link(f"{link.name}_part{k}", mass, (Shape(shape.kind, shape.size),), link.rgba)
            joint = Joint(f"{link.name}_part{k}_joint", "fixed", link.name, part.name, shape.xyz, shape.rpy)
            parts.setdefault(link.name, []).append((part, joint))
    new_links += [part for group in parts.values() for part, _ in group]
    new_joints: list[Joint] = []
    for joint in joints:
        new_joints.append(joint)
        new_joints += [j for _, j in parts.get(joint.child, ())]
    taken = {link.name for link in links} | {joint.name for joint in joints}
    clashes = taken & {n for group in parts.values() for part, j in group for n in (part.name, j.name)}
    if clashes:
        raise ValueError(f"split parts clash with existing names: {sorted(clashes)}")
    return tuple(new_links), tuple(new_joints)


# ----------------------------------------------------------------------------------- XML
def _num(x: float) -> str:
    return f"{float(x):.9g}"


def _fmt(values: Iterable[float]) -> str:
    return " ".join(_num(v) for v in values)


def _link_xml(link: Link, inertia_at_origin: bool = False) -> str:
    mass, com, i = link_inertial(link)
    if inertia_at_origin:  # the same inertia, about the link origin
        i = i + mass * (com @ com * np.eye(3) - np.outer(com, com))
        com = np.zeros(3)
    parts = [
        f'  <link name="{link.name}">',
        f'    <inertial><origin xyz="{_fmt(com)}" rpy="0 0 0"/><mass value="{_num(mass)}"/>'
        f'<inertia ixx="{_num(i[0, 0])}" ixy="{_num(i[0, 1])}" ixz="{_num(i[0, 2])}" '
        f'iyy="{_num(i[1, 1])}" iyz="{_num(i[1, 2])}" izz="{_num(i[2, 2])}"/></inertial>',
    ]
    for shape in link.shapes:
        origin = f'<origin xyz="{_fmt(shape.xyz)}" rpy="{_fmt(shape.rpy)}"/>'
        geometry = f"<geometry>{shape.geometry_xml()}</geometry>"
        parts.append(f'    <visual>{origin}{geometry}<material name="{link.name}_color">'
                     f'<color rgba="{_fmt(link.rgba)}"/></material></visual>')
        parts.append(f"    <collision>{origin}{geometry}</collision>")
    parts.append("  </link>")
    return "\n".join(parts)


def _joint_xml(joint: Joint) -> str:
    parts = [
        f'  <joint name="{joint.name}" type="{joint.type}">',
        f'    <parent link="{joint.parent}"/><child link="{joint.child}"/>',
        f'    <origin xyz="{_fmt(joint.xyz)}" rpy="{_fmt(joint.rpy)}"/>',
    ]
    if joint.type != "fixed":
        limits = "" if joint.lower is None or joint.upper is None else \
            f'lower="{_num(joint.lower)}" upper="{_num(joint.upper)}" '
        parts.append(f'    <axis xyz="{_fmt(joint.axis)}"/>')
        parts.append(f'    <limit {limits}effort="{_num(joint.effort)}" velocity="{_num(joint.velocity)}"/>')
    parts.append("  </joint>")
    return "\n".join(parts)


def _check_tree(links: Sequence[Link], joints: Sequence[Joint]) -> None:
    names = [link.name for link in links]
    if len(set(names)) != len(names):
        raise ValueError("duplicate link names")
    children = [j.child for j in joints]
    if len(set(children)) != len(children):
        raise ValueError("a link is the child of more than one joint")
    missing = {n for j in joints for n in (j.parent, j.child)} - set(names)
    if missing:
        raise ValueError(f"joints refer to unknown links: {sorted(missing)}")
    roots = set(names) - set(children)
    if len(roots) != 1:
        raise ValueError(f"expected one root link, found {sorted(roots)}")


def urdf_xml(robot_name: str, links: Sequence[Link], joints: Sequence[Joint]) -> str:
    """URDF text of a tree of links and joints (deterministic: same input, same text).

    The root link's inertial frame is its link frame: PyBullet's base pose
    (``resetBasePositionAndOrientation``, ``getBasePositionAndOrientation``) is the pose of the
    root's inertial frame, so with it the base pose is the root link's frame.  (With the centre
    of mass of a pedestal's shapes as inertial origin the whole robot would sit that far off.)
    """
    _check_tree(links, joints)
    children = {joint.child for joint in joints}
    body = [_link_xml(link, inertia_at_origin=link.name not in children) for link in links]
    body += [_joint_xml(joint) for joint in joints]
    return f'<?xml version="1.0"?>\n<robot name="{robot_name}">\n' + "\n".join(body) + "\n</robot>\n"


def write_urdf(name: str, xml: str) -> Path:
    """Write ``xml`` to the cache as ``<name>-<sha1[:12]>.urdf`` (atomically) and return the path."""
    digest = hashlib.sha1(xml.encode()).hexdigest()[:12]
    path = CACHE_DIR / f"{name}-{digest}.urdf"
    if path.exists():
        return path
    CACHE_DIR.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=CACHE_DIR, prefix=f".{name}-", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(xml)
        os.chmod(tmp, 0o644)  # mkstemp makes it private; the cache is readable like any URDF
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
