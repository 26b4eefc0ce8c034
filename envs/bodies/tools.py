"""Hand-held tools from primitive boxes and cylinders (no meshes).

Every tool is one multibody with a dynamic base; the env attaches it to the gripper with a fixed
constraint and keeps its gravity at 0. Frames are documented in ``TOOL_CANONICAL``.

Spoon and cup frames versus the reference meshes: the reference spoon and cup meshes have their
"up" axis (bowl opening, cup axis) along mesh +y and the spoon handle along mesh +z. Ours are that
frame rotated so that up is +z: ``our_orientation = reference_orientation ∘ UPSTREAM_TO_BODY[tool]``
with the same origin. Compose the reference attachment RPY offsets (section 1.7) with
``UPSTREAM_TO_BODY`` to hold our tools exactly as the reference robots hold theirs. The wiper is
the reference URDF itself (identity).
"""
from __future__ import annotations

from typing import NamedTuple, Sequence

import numpy as np
import pybullet as p

__all__ = ["TOOL_CANONICAL", "UPSTREAM_TO_BODY", "CUP_BOTTOM", "CUP_TOP", "CUP_INNER_RADIUS", "CUP_FLOOR_Z",
           "CUP_RIM_Z", "CUP_FLOOR_RADIUS", "CUP_RIM_RADIUS", "CUP_STRAIGHT_FROM", "CUP_WALL_THICKNESS",
           "CUP_TOP_WALL_THICKNESS", "CUP_ROLLING_FRICTION", "CUP_PROFILES", "CUP_RIM", "TOOL_CORE",
           "SPOON_BOWL_HALF", "WIPER_CLOTH_LINK", "WallRing", "spoon", "cup", "cup_wall", "cup_parts", "wiper"]

TOOL_CANONICAL: dict[str, str] = {
    "spoon": "bowl centred on the body origin, plate top at z +0.0015, opening towards body +z, "
             "rims up to z 0.012; handle along body -y (y -0.029 to -0.149, at z +0.012). "
             "Upright: body z = world z. Mass 1 kg.",
    "cup": "the reference mesh's origin, axis along body +z (mesh +y); tapered as the reference's: inner "
           "floor at z 0.0074, rim at z 0.1275, inner radius 0.0293 at the floor widening to 0.0401 at z 0.0975, "
           "straight from there to the rim (14-sided rings, inscribed radii), walls 0.004 thick, 0.007 in the "
           "straight top. Upright: body z = world z. Mass 1 kg.",
    "wiper": "reference URDF frame: handle box centred 0.01 below the base frame, link 0 'tool' box "
             "0.035 below the base, link 1 'cloth' box a further 0.004 below; the cloth (link 1, "
             "the wiping surface) faces body -z. 0.1 kg per link.",
}

#: quaternion q with our_body_orientation = reference_mesh_orientation ∘ q (R_x(-pi/2) for spoon and cup)
UPSTREAM_TO_BODY: dict[str, tuple[float, float, float, float]] = {
    "spoon": tuple(p.getQuaternionFromEuler((-np.pi / 2, 0.0, 0.0))),
    "cup": tuple(p.getQuaternionFromEuler((-np.pi / 2, 0.0, 0.0))),
    "wiper": (0.0, 0.0, 0.0, 1.0),
}

#: the reference's cup "bottom" and "top centre" points (its reward and in-cup check use them; they are
#: not the physical floor and rim: those are ``CUP_FLOOR_Z`` and ``CUP_RIM_Z``)
CUP_BOTTOM = (0.0, 0.0, -0.01)
CUP_TOP = (0.0, 0.0, 0.115)
#: The reference cup's inner profile (plastic_coffee_cup_vhacd.obj at scale 0.045, 68 convex pieces),
#: measured by ray casts from its axis (24 directions every 5 mm): floor at 0.0074; a cone of slope 0.12,
#: inner radius 0.0305 at 0.015 to 0.0401 at 0.095 (over a 5 mm fillet at the floor); then straight, 0.0404
#: to 0.0406, from 0.10 to the rim at 0.1275 (outer radius 0.048 there). The straight top holds the water of
#: a cup tilted to 90°: it leaves only beyond that. Ours: the same cone (without the fillet) and straight top,
#: as 14-sided rings whose inscribed radius is set so that their mean radius is the reference's (× 1.0084).
CUP_FLOOR_Z = 0.0074
CUP_RIM_Z = 0.1275
CUP_RIM_RADIUS = 0.0401  # inscribed; mean 0.0404
CUP_STRAIGHT_FROM = 0.0975  # where the cone meets the straight top
CUP_FLOOR_RADIUS = CUP_RIM_RADIUS - 0.12 * (CUP_STRAIGHT_FROM - CUP_FLOOR_Z)  # the cone at the floor, 0.0293
CUP_INNER_RADIUS = 0.045  # the former straight cup (``profile="straight"``), kept for comparisons
CUP_CONE_RADII = (0.028, 0.042)  # the former tapered cup (``profile="cone"``): one cone from floor to rim
CUP_WALL_THICKNESS = 0.004  # the cone's walls and the floor disc (the reference's: 4.0–4.6 mm)
CUP_TOP_WALL_THICKNESS = 0.007  # the straight top's walls (the reference's: 5.8 mm, 7.4 mm at the rim)
#: Rolling friction of the tapered cup's surface, which the reference's lacks: it stands in for that surface's
#: seams (its 68 convex pieces meet in inward steps of up to 1.2 mm near the lip's side, 3 mm near the rim
#: elsewhere), which slow the water as it rolls out. Calibrated on the tilt probe (benchmarks/cup_outflow.py,
#: seeds 0–3): the tilts at which 10 / 50 / 90 % of the water has left are then the reference's within 1°.
CUP_ROLLING_FRICTION = 0.0003
CUP_PROFILES = ("tapered", "cone", "straight")
#: a point inside each tool's solid, body frame (the spoon's plate centre, the cup's bottom disc centre;
#: the cup's floor disc is 4 mm thick, so its centre is 2 mm under the floor in both profiles)
TOOL_CORE = {"spoon": (0.0, 0.0, -0.0035), "cup": (0.0, 0.0, CUP_FLOOR_Z - 0.002),
             "straight cup": (0.0, 0.0, CUP_BOTTOM[2] - 0.002)}
#: the rim of each cup profile: (height of its top edge, radius of the wall's middle there), body frame
#: (the tapered cup's: the middle of the reference rim's top face, radius 0.0404 to 0.0478; ours is 0.0401 to
#: 0.0471 at the walls' middles, 0.0412 to 0.0483 at their joints)
CUP_RIM: dict[str, tuple[float, float]] = {"tapered": (CUP_RIM_Z, 0.044),
                                           "cone": (CUP_RIM_Z, CUP_CONE_RADII[1] + 0.002),
                                           "straight": (CUP_TOP[2], CUP_INNER_RADIUS + 0.002)}
SPOON_BOWL_HALF = (0.016, 0.025)  # half width (x) and half length (y) of the spoon's plate
WIPER_CLOTH_LINK = 1

_IDENTITY = (0.0, 0.0, 0.0, 1.0)
CUP_COLOR = (0.6, 0.8, 1.0, 0.75)
MAX_PARTS = 16  # PyBullet's compound-shape arrays crash (segfault) beyond 16 children


def _boxes_body(client: int, mass: float, boxes: Sequence[tuple], color: Sequence[float],
                pos: Sequence[float], orn: Sequence[float], cylinders: Sequence[tuple] = ()) -> int:
    """A rigid tool of ``boxes`` (half extents, pos, orn) and ``cylinders`` (radius, length, pos).

    The first part is the base, every further part a link on a fixed joint: one primitive per
    link.  (A compound shape on a moving body makes PyBullet's contacts depend on earlier
    episodes, which would break seeded determinism.)  The base's inertial frame is the body origin.
    """
    parts = [(p.GEOM_BOX, dict(halfExtents=b[0]), b[1], b[2]) for b in boxes]
    parts += [(p.GEOM_CYLINDER, dict(radius=c[0], height=c[1]), c[2], _IDENTITY) for c in cylinders]
    shapes = []
    for index, (kind, size, offset, rotation) in enumerate(parts):
        # the base's shape sits at its pose inside the base frame; links are placed at theirs
        frame = dict(collisionFramePosition=offset, collisionFrameOrientation=rotation) if index == 0 else {}
        col = p.createCollisionShape(kind, **size, **frame, physicsClientId=client)
        visual_size = {("length" if k == "height" else k): v for k, v in size.items()}  # the visual API's name
        visual_frame = dict(visualFramePosition=offset, visualFrameOrientation=rotation) if index == 0 else {}
        vis = p.createVisualShape(kind, **visual_size, **visual_frame, rgbaColor=color, physicsClientId=client)
        shapes.append((col, vis))
    part_mass = mass / len(parts)
    base_col, base_vis = shapes[0]
    links = parts[1:]
    return p.createMultiBody(
        part_mass, base_col, base_vis, pos, orn,
        linkMasses=[part_mass] * len(links),
        linkCollisionShapeIndices=[col for col, _ in shapes[1:]],
        linkVisualShapeIndices=[vis for _, vis in shapes[1:]],
        linkPositions=[part[2] for part in links], linkOrientations=[part[3] for part in links],
        linkInertialFramePositions=[(0, 0, 0)] * len(links),
        linkInertialFrameOrientations=[_IDENTITY] * len(links),
        linkParentIndices=[0] * len(links), linkJointTypes=[p.JOINT_FIXED] * len(links),
        linkJointAxis=[(0, 0, 1)] * len(links), physicsClientId=client,
    )


def spoon(client: int, pos: Sequence[float] = (0.0, 0.0, 0.0), orn: Sequence[float] = _IDENTITY) -> int:
    """Spoon: a flat 0.032 × 0.05 bowl with rims up to z 0.012 and a 0.12 m handle (mass 1 kg)."""
    hx, hy = SPOON_BOWL_HALF
    # Plate top at z +0.0015. Parts are thick (1 cm plate, 4 mm rims) so that a particle pushed
    # by the others cannot tunnel through them in one 0.02 s step.
    top, t, w, rim_top = 0.0015, 0.005, 0.002, 0.012  # plate top, plate half thickness, rim half width
    rim_h, rim_z = (rim_top - top) / 2 + t, (rim_top + top) / 2 - t
    boxes = [
        ((hx, hy, t), (0.0, 0.0, top - t), _IDENTITY),                      # plate
        ((w, hy + 2 * w, rim_h), (hx + w, 0.0, rim_z), _IDENTITY),          # side rims
        ((w, hy + 2 * w, rim_h), (-hx - w, 0.0, rim_z), _IDENTITY),
        ((hx, w, rim_h), (0.0, hy + w, rim_z), _IDENTITY),                  # tip rim
        ((hx, w, rim_h), (0.0, -hy - w, rim_z), _IDENTITY),                 # back rim
        ((0.006, 0.06, 0.002), (0.0, -hy - 2 * w - 0.06, rim_top), _IDENTITY),  # handle
    ]
    return _boxes_body(client, 1.0, boxes, (0.75, 0.75, 0.8, 1.0), pos, orn)


class WallRing(NamedTuple):
    """One ring of the cup's wall: its inner face from ``low`` to ``high`` ((height, radius), body frame)."""

    low: tuple[float, float]
    high: tuple[float, float]
    thickness: float


def cup_wall(profile: str = "tapered") -> list[WallRing]:
    """The cup's wall rings, from the floor disc's underside to the rim (see ``cup_parts``)."""
    if profile not in CUP_PROFILES:
        raise ValueError(f"unknown cup profile {profile!r}; allowed: {list(CUP_PROFILES)}")
    thick = CUP_WALL_THICKNESS
    if profile == "straight":
        return [WallRing((CUP_BOTTOM[2] - thick, CUP_INNER_RADIUS), (CUP_TOP[2], CUP_INNER_RADIUS), thick)]
    z0 = CUP_FLOOR_Z - thick
    if profile == "cone":
        return [WallRing((z0, CUP_CONE_RADII[0]), (CUP_RIM_Z, CUP_CONE_RADII[1]), thick)]
    cone = (CUP_RIM_RADIUS - CUP_FLOOR_RADIUS) / (CUP_STRAIGHT_FROM - CUP_FLOOR_Z)
    top = (CUP_STRAIGHT_FROM, CUP_RIM_RADIUS)
    return [WallRing((z0, CUP_FLOOR_RADIUS - cone * thick), top, thick),
            WallRing(top, (CUP_RIM_Z, CUP_RIM_RADIUS), CUP_TOP_WALL_THICKNESS)]


def _wall_ring(n_walls: int, ring: WallRing, below: float) -> list[tuple]:
    """``n_walls`` boxes whose inner faces run along ``ring``, each reaching ``below`` further down along its
    face (an overlap that closes the seam with the ring under it)."""
    (z_a, r_a), (z_b, r_b), thick = ring
    lean = np.arctan2(r_b - r_a, z_b - z_a)  # the wall's angle from the vertical
    half_h = (np.hypot(r_b - r_a, z_b - z_a) + below) / 2  # half length along the wall
    middle = np.array([(r_a + r_b) / 2, (z_a + z_b) / 2]) - below / 2 * np.array([np.sin(lean), np.cos(lean)])
    # the box's centre: half a thickness out along the face's normal
    r_mid, z_mid = middle + thick / 2 * np.array([np.cos(lean), -np.sin(lean)])
    # outer edges meet at the ring's widest radius; lower down neighbours overlap outside the cavity
    half_side = (max(r_a, r_b) + thick) * np.tan(np.pi / n_walls)
    boxes = []
    for k in range(n_walls):
        angle = 2 * np.pi * k / n_walls
        # lean the box out about its tangent axis (box y), then turn it to its place on the ring
        orn = p.multiplyTransforms((0, 0, 0), p.getQuaternionFromEuler((0.0, 0.0, angle)),
                                   (0, 0, 0), p.getQuaternionFromEuler((0.0, lean, 0.0)))[1]
        centre = (r_mid * np.cos(angle), r_mid * np.sin(angle), z_mid)
        boxes.append(((thick / 2, half_side, half_h), centre, tuple(orn)))
    return boxes


def cup_parts(n_walls: int = 14, profile: str = "tapered") -> tuple[list[tuple], list[tuple]]:
    """The cup's primitives: wall boxes (half extents, pos, orn), ``n_walls`` per ring of ``cup_wall(profile)``,
    and the floor cylinder (radius, length, pos), in the body frame.

    ``tapered`` (default) follows the reference cup: a cone from ``CUP_FLOOR_RADIUS`` to ``CUP_RIM_RADIUS`` with
    walls ``CUP_WALL_THICKNESS`` thick, then straight from ``CUP_STRAIGHT_FROM`` to the rim with walls
    ``CUP_TOP_WALL_THICKNESS`` thick (two rings). Kept for comparisons, one ring each: ``cone``, the former tapered
    cup (one cone, radius 0.028 to 0.042, the same floor and rim, 4 mm walls), and ``straight``, the first cup
    (inner radius ``CUP_INNER_RADIUS``, floor at z -0.01, rim at 0.115).
    """
    rings = cup_wall(profile)
    boxes = []
    for index, ring in enumerate(rings):
        boxes += _wall_ring(n_walls, ring, below=CUP_WALL_THICKNESS if index else 0.0)
    (z0, r0), thick = rings[0].low, rings[0].thickness
    bottom = [(r0 + thick, CUP_WALL_THICKNESS, (0.0, 0.0, z0 + CUP_WALL_THICKNESS / 2))]
    return boxes, bottom


def cup(client: int, pos: Sequence[float] = (0.0, 0.0, 0.0), orn: Sequence[float] = _IDENTITY,
        n_walls: int = 14, profile: str = "tapered", rolling_friction: float | None = None) -> int:
    """Cup: a floor disc and rings of ``n_walls`` thin boxes, 1 kg (see ``cup_parts``). Its surface's rolling
    friction is ``rolling_friction``, by default ``CUP_ROLLING_FRICTION`` for the tapered cup and 0 (PyBullet's)
    for the profiles kept for comparisons."""
    boxes, bottom = cup_parts(n_walls, profile)
    body = _boxes_body(client, 1.0, boxes, CUP_COLOR, pos, orn, cylinders=bottom)
    if rolling_friction is None:
        rolling_friction = CUP_ROLLING_FRICTION if profile == "tapered" else 0.0
    if rolling_friction:
        for link in range(-1, p.getNumJoints(body, physicsClientId=client)):
            p.changeDynamics(body, link, rollingFriction=rolling_friction, physicsClientId=client)
    return body


def wiper(client: int, pos: Sequence[float] = (0.0, 0.0, 0.0), orn: Sequence[float] = _IDENTITY) -> int:
    """Bed-bathing wiper: handle (base), tool (link 0) and cloth (link 1) boxes, fixed joints."""
    def box(half: Sequence[float], offset: Sequence[float] = (0.0, 0.0, 0.0)) -> tuple[int, int]:
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, collisionFramePosition=offset,
                                     physicsClientId=client)
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, visualFramePosition=offset,
                                  rgbaColor=(1.0, 1.0, 1.0, 1.0), physicsClientId=client)
        return col, vis
    handle = box((0.02, 0.02, 0.03), (0.0, 0.0, -0.01))
    tool = box((0.05, 0.025, 0.005))
    cloth = box((0.045, 0.02, 0.0025))
    return p.createMultiBody(
        0.1, handle[0], handle[1], pos, orn,
        linkMasses=[0.1, 0.1], linkCollisionShapeIndices=[tool[0], cloth[0]],
        linkVisualShapeIndices=[tool[1], cloth[1]], linkPositions=[(0.0, 0.0, -0.035), (0.0, 0.0, -0.004)],
        linkOrientations=[_IDENTITY] * 2, linkInertialFramePositions=[(0.0, 0.0, 0.0)] * 2,
        linkInertialFrameOrientations=[_IDENTITY] * 2, linkParentIndices=[0, 1],
        linkJointTypes=[p.JOINT_FIXED] * 2, linkJointAxis=[(0.0, 0.0, 1.0)] * 2, physicsClientId=client)
