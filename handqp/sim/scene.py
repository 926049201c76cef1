"""Scene: the MuJoCo model of a hand, the RRC arena and the cube, built with MjSpec.

The hand comes from the same URDF and meshes Pinocchio loads, so both agree on
kinematics and inertia. What the URDF does not carry is added here:

- a site at every fingertip frame (named ``tip_<k>``) and, by default, a sphere of
  the fingertip radius as the fingertip's collision geometry;
- one torque actuator per joint, limited to the hand's torque limits;
- the arena: a table whose top is the plane z = 0 and a circular boundary of inner
  radius 0.195 m (boxes for collision, the package's mesh for looks);
- the cube: 65 mm, 94 g, a free body starting at (0, 0, 0.0325), with the inertia
  the official simulator gives it (7.90e-5 kg m^2 about each axis).

Friction follows the official simulator (trifinger-simulation on PyBullet, see
``docs/official_world.md``): each surface has a coefficient and a contact between two
surfaces has their product, as in Bullet. MuJoCo instead takes the larger of two
geoms' coefficients, or the coefficient of the geom with the higher ``priority``; the
scene therefore gives every geom the coefficient of the pairs it takes part in: the
cube has the lowest priority, fingertips and links the middle one (their friction is
the tip-cube and link-cube product), and the table and the boundary the highest. Table
and boundary exist twice at the same place, one copy colliding with the cube (the
cube-table and cube-boundary products), one with the fingertips (tip-table and
tip-boundary). Every contact has condim 3: sliding friction only, no torsional or
rolling friction.

Contact filtering: fingertips touch the table, the boundary and the cube; finger
links touch only the cube; the cube touches everything.
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from handqp.errors import HandQPError, HandQPWarning, InvalidInput
from handqp.hand_model import HandModel
from handqp.rrc import world

__all__ = ["INERTIA_FLOOR", "SceneConfig", "build_scene", "package_root", "repair_inertias"]

_PACKAGE_PREFIX = "package://"
# contype/conaffinity bits: cube-world, hand-cube, tip-world contacts
_CUBE_WORLD_BIT, _HAND_CUBE_BIT, _TIP_WORLD_BIT = 1, 2, 4
# geom priorities: the higher one's friction acts in a contact
_CUBE_PRIORITY, _HAND_PRIORITY, _WORLD_PRIORITY = 0, 1, 2

INERTIA_FLOOR = 1e-3
"""A link's principal moment of inertia below this fraction of its largest one is
raised to it when the MuJoCo model is built (:func:`repair_inertias`)."""


@dataclass(frozen=True)
class SceneConfig:
    """Physical parameters of the scene (RRC simulator values by default).

    Attributes:
        timestep: physics time step [s].
        cube_size: cube edge length [m].
        cube_mass: cube mass [kg].
        cube_friction: friction coefficient of the cube's surface (official: 1.0).
        tip_friction: of the fingertips' surface (official: 0.5).
        link_friction: of the finger links' surface (official: 0.5).
        table_friction: of the table's surface (official: 1.0).
        boundary_friction: of the boundary's surface (official: 0.5).
            A contact's sliding friction is the product of its two surfaces'
            coefficients: tip-cube 0.5, link-cube 0.5, cube-table 1.0, cube-boundary
            0.5, tip-table 0.5, tip-boundary 0.25 by default
            (:meth:`pair_friction`).
        cube_inertia: the cube's moment of inertia about each axis [kg m^2]; None:
            MuJoCo's value of a uniform box of ``cube_mass``.
        tip_collision: "sphere" (a sphere of the hand's tip radius at each tip frame)
            or "mesh" (the URDF's fingertip mesh).
        arena_radius: inner radius of the circular boundary [m].
        boundary_height: height of the boundary wall [m].
        boundary_segments: number of boxes approximating the wall.
        arena: include table and boundary.
        cube: include the cube.
        impratio: ratio of frictional to normal constraint impedance (MuJoCo
            ``opt.impratio``); larger values make friction stiffer, so a fingertip
            loaded well inside its friction cone does not creep along the face.
        noslip_iterations: iterations of MuJoCo's no-slip post-solver (0: off). With
            MuJoCo's soft contacts alone, fingertips holding the cube at a
            tangential/normal force ratio of ~0.25 (far inside mu = 1) creep along the
            faces at 3-4 mm/s until they slide off; 5 no-slip iterations stop that
            (5 seeds x 40 s, triangle grasp: pinv drops 14 -> 1, QP 19 -> 0).
        motor_torque_limit: the simulator's torque clip [N m] (official:
            ``SimFinger.max_motor_torque = 0.396``); the actuators clip at the smaller
            of it and the hand's own limit. None: the hand's limit only.
        joint_limit_timeconst: time constant of MuJoCo's joint-limit constraint
            (``solreflimit``) [s]; 0.02 is MuJoCo's default, a soft stop that a load
            beyond the motor's torque pushes a few mrad past the limit; smaller values
            (down to 2 time steps) make the stop stiffer.
    """

    timestep: float = 0.001
    cube_size: float = world.CUBE_SIZE
    cube_mass: float = world.CUBE_MASS
    cube_friction: float = world.CUBE_FRICTION
    tip_friction: float = world.TIP_FRICTION
    link_friction: float = world.LINK_FRICTION
    table_friction: float = world.TABLE_FRICTION
    boundary_friction: float = world.BOUNDARY_FRICTION
    cube_inertia: float | None = world.CUBE_INERTIA
    tip_collision: str = "sphere"
    arena_radius: float = 0.195
    boundary_height: float = 0.175
    boundary_segments: int = 32
    arena: bool = True
    cube: bool = True
    impratio: float = 1.0
    noslip_iterations: int = 5
    joint_limit_timeconst: float = 0.02
    motor_torque_limit: float | None = world.TORQUE_CLIP

    def __post_init__(self) -> None:
        if self.tip_collision not in ("sphere", "mesh"):
            raise InvalidInput(
                f"tip_collision must be 'sphere' or 'mesh', got {self.tip_collision!r}"
            )
        for name in (
            "timestep",
            "cube_size",
            "cube_mass",
            "arena_radius",
            "boundary_height",
            "joint_limit_timeconst",
        ):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise InvalidInput(f"{name} must be finite and positive, got {value}")
        for name in (
            "cube_friction",
            "tip_friction",
            "link_friction",
            "table_friction",
            "boundary_friction",
        ):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise InvalidInput(f"{name} must be finite and >= 0, got {value}")
        limit = self.motor_torque_limit
        if limit is not None and not (np.isfinite(limit) and limit > 0):
            raise InvalidInput(
                f"motor_torque_limit must be None or finite and positive [N m], got {limit}"
            )
        inertia = self.cube_inertia
        if inertia is not None and not (np.isfinite(inertia) and inertia > 0):
            raise InvalidInput(
                f"cube_inertia must be None or finite and positive [kg m^2], got {inertia}"
            )

    def torque_limit(self, hand: HandModel) -> np.ndarray:
        """The torque clip of each joint [N m]: the hand's limit, capped by
        ``motor_torque_limit``."""
        if self.motor_torque_limit is None:
            return hand.tau_max.copy()
        return np.minimum(hand.tau_max, self.motor_torque_limit)

    def pair_friction(self) -> dict[str, float]:
        """Sliding friction of each contact pair: the product of its surfaces'."""
        cube, tip = self.cube_friction, self.tip_friction
        return {
            "tip-cube": tip * cube,
            "link-cube": self.link_friction * cube,
            "cube-table": self.table_friction * cube,
            "cube-boundary": self.boundary_friction * cube,
            "tip-table": self.table_friction * tip,
            "tip-boundary": self.boundary_friction * tip,
        }


def package_root() -> Path:
    """Folder that ``package://`` URIs of robot-properties-fingers resolve against."""
    from robot_properties_fingers import get_urdf_base_path

    return get_urdf_base_path("_root_").parent.parent


def _resolve(uri: str) -> str:
    if uri.startswith(_PACKAGE_PREFIX):
        return str(package_root() / uri[len(_PACKAGE_PREFIX) :])
    return uri


def _hand_spec(hand: HandModel) -> mujoco.MjSpec:
    if hand.urdf_path is None:
        raise InvalidInput(
            f"hand {hand.name!r} has no urdf_path; build it with HandModel.from_urdf to simulate it"
        )
    text = hand.urdf_path.read_text()
    # Keep the visual geometry (for rendering); the URDF importer drops it by default.
    text = re.sub(
        r"(<robot\b[^>]*>)",
        r'\1<mujoco><compiler discardvisual="false"/></mujoco>',
        text,
        count=1,
    )
    spec = mujoco.MjSpec.from_string(text)
    for mesh in spec.meshes:
        path = _resolve(mesh.file)
        if not path.startswith("/"):
            path = str(hand.urdf_path.parent / path)
        mesh.file = path
    return spec


def repair_inertias(spec: mujoco.MjSpec) -> list[str]:
    r"""Make every link's inertia one MuJoCo accepts; returns the links changed.

    MuJoCo needs each body's inertia tensor positive definite and its principal moments
    to satisfy the triangle inequality :math:`I_1 \le I_2 + I_3`. A URDF may round a
    small moment to zero (the TriFingerEdu's ``finger_lower_link_*`` give
    ``izz="0.00000"``); Pinocchio accepts it, MuJoCo does not. Each principal moment
    is raised to at least :data:`INERTIA_FLOOR` times the largest one, about the same
    principal axes, and one :class:`~handqp.errors.HandQPWarning` names the links and
    their moments before and after [kg m^2].

    Raises:
        HandQPError: a link's inertia is not finite, has no positive moment, or breaks
            the triangle inequality (the fix: correct the link's ``<inertia>`` in the
            URDF).
    """
    changed, details = [], []
    for body in spec.bodies:
        full = np.array(body.fullinertia, dtype=float)  # ixx iyy izz ixy ixz iyz
        if np.isnan(full[0]):
            continue  # no full inertia: MuJoCo's diagonal one, or from the geometry
        ixx, iyy, izz, ixy, ixz, iyz = full
        tensor = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        if not np.isfinite(tensor).all():
            raise HandQPError(
                f"link {body.name!r}: its inertia is not finite; correct its <inertia> in the URDF"
            )
        moments, axes = np.linalg.eigh(tensor)
        largest = moments[-1]
        if not largest > 0:
            raise HandQPError(
                f"link {body.name!r}: its inertia has no positive principal moment "
                f"({moments} kg m^2); correct its <inertia> in the URDF"
            )
        repaired = np.maximum(moments, INERTIA_FLOOR * largest)
        if repaired[2] > (repaired[0] + repaired[1]) * (1 + 1e-9):
            raise HandQPError(
                f"link {body.name!r}: its principal moments {repaired} kg m^2 break the "
                "triangle inequality I_1 <= I_2 + I_3 that MuJoCo requires; correct its "
                "<inertia> in the URDF"
            )
        if np.array_equal(repaired, moments):
            continue
        new = axes @ np.diag(repaired) @ axes.T
        body.fullinertia = [new[0, 0], new[1, 1], new[2, 2], new[0, 1], new[0, 2], new[1, 2]]
        changed.append(body.name)
        details.append(f"{body.name!r}: {moments} raised to {repaired}")
    if changed:
        warnings.warn(
            "principal moments of inertia [kg m^2] raised for MuJoCo, which needs them "
            f"positive: {'; '.join(details)}; correct the links' <inertia> in the URDF to "
            "silence this",
            HandQPWarning,
            stacklevel=3,
        )
    return changed


def _tip_bodies(spec: mujoco.MjSpec, hand: HandModel) -> list[tuple[mujoco.MjsBody, np.ndarray]]:
    """Body holding each tip frame and the frame's position in it."""
    out = []
    for fid in hand.tip_frame_ids:
        frame = hand.model.frames[fid]
        # Walk up the Pinocchio frame tree to the first frame that is a link of the
        # spec. Placements of frames between a joint and its next joint are all
        # relative to that joint, so the offset is ancestor^-1 * frame.
        ancestor = frame
        while spec.body(ancestor.name) is None:
            ancestor = hand.model.frames[ancestor.parentFrame]
        offset = ancestor.placement.inverse() * frame.placement
        out.append((spec.body(ancestor.name), np.array(offset.translation)))
    return out


def _world_geom(
    parent: mujoco.MjsBody, name: str, friction: float, bit: int, **fields: object
) -> mujoco.MjsGeom:
    """A static geom that collides only with the geoms whose contype has ``bit``, and
    whose friction acts in those contacts (the highest priority)."""
    geom = parent.add_geom(name=name, **fields)
    geom.contype, geom.conaffinity = 0, bit
    geom.priority = _WORLD_PRIORITY
    geom.friction = [friction, 0.0, 0.0]
    geom.condim = 3
    return geom


def _add_arena(spec: mujoco.MjSpec, config: SceneConfig) -> None:
    world = spec.worldbody
    pairs = config.pair_friction()
    # one copy for the cube's contacts (drawn), one for the fingertips' (hidden)
    copies = (
        ("", pairs["cube-table"], pairs["cube-boundary"], _CUBE_WORLD_BIT, 0),
        ("_tip", pairs["tip-table"], pairs["tip-boundary"], _TIP_WORLD_BIT, 3),
    )
    n = config.boundary_segments
    thickness = 0.01
    half_len = config.arena_radius * np.tan(np.pi / n) + 1e-3
    for suffix, table_mu, boundary_mu, bit, group in copies:
        _world_geom(
            world,
            f"table{suffix}",
            table_mu,
            bit,
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[0.36, 0.36, 0.01],
            pos=[0, 0, -0.01],
            rgba=[0.31, 0.27, 0.25, 1],
            group=group,
        )
        for k in range(n):
            angle = 2 * np.pi * k / n
            r = config.arena_radius + thickness / 2
            _world_geom(
                world,
                f"boundary{suffix}_{k}",
                boundary_mu,
                bit,
                type=mujoco.mjtGeom.mjGEOM_BOX,
                size=[thickness / 2, half_len, config.boundary_height / 2],
                pos=[r * np.cos(angle), r * np.sin(angle), config.boundary_height / 2],
                quat=[np.cos(angle / 2), 0, 0, np.sin(angle / 2)],
                rgba=[0.95, 0.95, 0.95, 0.35],
                group=group,
            )


def _add_cube(spec: mujoco.MjSpec, config: SceneConfig) -> None:
    half = config.cube_size / 2
    body = spec.worldbody.add_body(name="cube", pos=[0, 0, half])
    body.add_freejoint(name="cube")
    if config.cube_inertia is not None:
        body.explicitinertial = True
        body.mass = config.cube_mass
        body.ipos = [0.0, 0.0, 0.0]  # the centre of mass at the cube's centre
        body.iquat = [1.0, 0.0, 0.0, 0.0]
        body.inertia = [config.cube_inertia] * 3
    geom = body.add_geom(
        name="cube",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[half, half, half],
        mass=config.cube_mass if config.cube_inertia is None else 0.0,
        rgba=[0.85, 0.55, 0.1, 1],
    )
    geom.contype, geom.conaffinity = _CUBE_WORLD_BIT, _HAND_CUBE_BIT
    geom.priority = _CUBE_PRIORITY
    geom.friction = [config.cube_friction, 0.0, 0.0]
    geom.condim = 3
    marker = spec.worldbody.add_body(name="goal", mocap=True, pos=[0, 0, half])
    marker.add_geom(
        name="goal",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[half, half, half],
        rgba=[0.1, 0.8, 0.2, 0.25],
        contype=0,
        conaffinity=0,
        group=2,
    )


def build_scene(hand: HandModel, config: SceneConfig | None = None) -> mujoco.MjModel:
    """Compile the MuJoCo model of ``hand`` in the RRC arena with the cube.

    Joint order and names are the URDF's, as in Pinocchio. Tip sites are named
    ``tip_0 .. tip_{m-1}``, tip collision geoms ``tip_geom_0 ..``.

    Raises:
        InvalidInput: sphere fingertips (``config.tip_collision``) on a hand whose
            ``tip_radius`` is 0, or a hand without a URDF.
        HandQPError: a link's inertia MuJoCo rejects and :func:`repair_inertias`
            cannot repair.
    """
    config = config or SceneConfig()
    if config.tip_collision == "sphere" and not hand.tip_radius > 0:
        raise InvalidInput(
            f"hand {hand.name!r} has tip_radius 0: sphere fingertips need its radius; build "
            "the hand with tip_radius=... [m] (the grasps read it too) or simulate the "
            "URDF's tip geometry with SceneConfig(tip_collision='mesh')"
        )
    spec = _hand_spec(hand)
    repair_inertias(spec)
    spec.option.timestep = config.timestep
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.impratio = config.impratio
    spec.option.noslip_iterations = config.noslip_iterations
    pairs = config.pair_friction()
    tip_bodies = _tip_bodies(spec, hand)
    tip_body_names = {body.name for body, _ in tip_bodies}
    for geom in spec.geoms:
        if geom.contype == 0 and geom.conaffinity == 0:
            continue  # visual geometry
        geom.group = 3
        if config.tip_collision == "sphere" and geom.parent.name in tip_body_names:
            geom.contype, geom.conaffinity = 0, 0  # replaced by the sphere below
        else:
            geom.contype, geom.conaffinity = _HAND_CUBE_BIT, 0
            geom.priority = _HAND_PRIORITY
            geom.friction = [pairs["link-cube"], 0.0, 0.0]
            geom.condim = 3
    for k, (body, pos) in enumerate(tip_bodies):
        body.add_site(name=f"tip_{k}", pos=pos, size=[0.002] * 3, rgba=[1, 0, 0, 1])
        if config.tip_collision == "sphere":
            radius = hand.tip_radius
            tip = body.add_geom(
                name=f"tip_geom_{k}",
                type=mujoco.mjtGeom.mjGEOM_SPHERE,
                size=[radius, 0, 0],
                pos=pos,
                rgba=[0.33, 0.36, 0.37, 1],
                group=3,
                mass=0,
            )
        else:
            tip = next(g for g in spec.geoms if g.parent.name == body.name and g.group == 3)
            tip.name = f"tip_geom_{k}"
        tip.contype, tip.conaffinity = _HAND_CUBE_BIT | _TIP_WORLD_BIT, 0
        tip.priority = _HAND_PRIORITY
        tip.friction = [pairs["tip-cube"], 0.0, 0.0]
        tip.condim = 3
    torque_limit = config.torque_limit(hand)
    for k, name in enumerate(hand.joint_names):
        joint = spec.joint(name)
        joint.range = [hand.q_min[k], hand.q_max[k]]
        joint.solref_limit = [config.joint_limit_timeconst, 1.0]
        act = spec.add_actuator(name=f"motor_{name}", target=name)
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange = [-torque_limit[k], torque_limit[k]]
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [-torque_limit[k], torque_limit[k]]
    if config.arena:
        _add_arena(spec, config)
    if config.cube:
        _add_cube(spec, config)
    return spec.compile()
