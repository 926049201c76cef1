"""Scene: the MuJoCo model of a hand, the RRC arena and the cube, built with MjSpec.

The hand comes from the same URDF and meshes Pinocchio loads, so both agree on
kinematics and inertia. What the URDF does not carry is added here:

- a site at every fingertip frame (named ``tip_<k>``) and, by default, a sphere of
  the fingertip radius as the fingertip's collision geometry;
- one torque actuator per joint, limited to the hand's torque limits;
- the arena: a table whose top is the plane z = 0 and a circular boundary of inner
  radius 0.195 m (boxes for collision, the package's mesh for looks);
- the cube: 65 mm, 94 g, friction 1.0, a free body starting at (0, 0, 0.0325).

Contact filtering: fingertips touch the table, the boundary and the cube; finger
links touch only the cube; the cube touches everything.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from handqp.errors import InvalidInput
from handqp.hand_model import HandModel

__all__ = ["SceneConfig", "build_scene", "package_root"]

_PACKAGE_PREFIX = "package://"
_TABLE_BIT, _LINK_BIT = 1, 2


@dataclass(frozen=True)
class SceneConfig:
    """Physical parameters of the scene (RRC simulator values by default).

    Attributes:
        timestep: physics time step [s].
        cube_size: cube edge length [m].
        cube_mass: cube mass [kg].
        cube_friction: sliding friction coefficient of the cube (MuJoCo takes the
            larger of the two geoms' coefficients, so this is the friction of every
            contact with the cube).
        other_friction: sliding friction of fingertips, table and boundary.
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
        joint_limit_timeconst: time constant of MuJoCo's joint-limit constraint
            (``solreflimit``) [s]; 0.02 is MuJoCo's default, a soft stop that a load
            beyond the motor's torque pushes a few mrad past the limit; smaller values
            (down to 2 time steps) make the stop stiffer.
    """

    timestep: float = 0.001
    cube_size: float = 0.065
    cube_mass: float = 0.094
    cube_friction: float = 1.0
    other_friction: float = 0.5
    tip_collision: str = "sphere"
    arena_radius: float = 0.195
    boundary_height: float = 0.175
    boundary_segments: int = 32
    arena: bool = True
    cube: bool = True
    impratio: float = 1.0
    noslip_iterations: int = 5
    joint_limit_timeconst: float = 0.02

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
        for name in ("cube_friction", "other_friction"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise InvalidInput(f"{name} must be finite and >= 0, got {value}")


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


def _add_arena(spec: mujoco.MjSpec, config: SceneConfig) -> None:
    world = spec.worldbody
    table = world.add_geom(
        name="table",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[0.36, 0.36, 0.01],
        pos=[0, 0, -0.01],
        rgba=[0.31, 0.27, 0.25, 1],
    )
    table.contype, table.conaffinity = _TABLE_BIT, _TABLE_BIT
    table.friction = [config.other_friction, 0.005, 0.0001]
    n = config.boundary_segments
    thickness = 0.01
    half_len = config.arena_radius * np.tan(np.pi / n) + 1e-3
    for k in range(n):
        angle = 2 * np.pi * k / n
        r = config.arena_radius + thickness / 2
        wall = world.add_geom(
            name=f"boundary_{k}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[thickness / 2, half_len, config.boundary_height / 2],
            pos=[r * np.cos(angle), r * np.sin(angle), config.boundary_height / 2],
            quat=[np.cos(angle / 2), 0, 0, np.sin(angle / 2)],
            rgba=[0.95, 0.95, 0.95, 0.35],
        )
        wall.contype, wall.conaffinity = _TABLE_BIT, _TABLE_BIT
        wall.friction = [config.other_friction, 0.005, 0.0001]


def _add_cube(spec: mujoco.MjSpec, config: SceneConfig) -> None:
    half = config.cube_size / 2
    body = spec.worldbody.add_body(name="cube", pos=[0, 0, half])
    body.add_freejoint(name="cube")
    geom = body.add_geom(
        name="cube",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[half, half, half],
        mass=config.cube_mass,
        rgba=[0.85, 0.55, 0.1, 1],
    )
    geom.contype, geom.conaffinity = _TABLE_BIT, _TABLE_BIT | _LINK_BIT
    geom.friction = [config.cube_friction, 0.005, 0.0001]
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
    """
    config = config or SceneConfig()
    spec = _hand_spec(hand)
    spec.option.timestep = config.timestep
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.impratio = config.impratio
    spec.option.noslip_iterations = config.noslip_iterations
    tip_bodies = _tip_bodies(spec, hand)
    tip_body_names = {body.name for body, _ in tip_bodies}
    for geom in spec.geoms:
        if geom.contype == 0 and geom.conaffinity == 0:
            continue  # visual geometry
        geom.group = 3
        if config.tip_collision == "sphere" and geom.parent.name in tip_body_names:
            geom.contype, geom.conaffinity = 0, 0  # replaced by the sphere below
        else:
            geom.contype, geom.conaffinity = _LINK_BIT, 0
    for k, (body, pos) in enumerate(tip_bodies):
        body.add_site(name=f"tip_{k}", pos=pos, size=[0.002] * 3, rgba=[1, 0, 0, 1])
        if config.tip_collision == "sphere":
            radius = hand.tip_radius if hand.tip_radius > 0 else 0.01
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
        tip.contype, tip.conaffinity = _TABLE_BIT, 0
        tip.friction = [config.other_friction, 0.005, 0.0001]
        tip.condim = 4
    for k, name in enumerate(hand.joint_names):
        joint = spec.joint(name)
        joint.range = [hand.q_min[k], hand.q_max[k]]
        joint.solref_limit = [config.joint_limit_timeconst, 1.0]
        act = spec.add_actuator(name=f"motor_{name}", target=name)
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange = [-hand.tau_max[k], hand.tau_max[k]]
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [-hand.tau_max[k], hand.tau_max[k]]
    if config.arena:
        _add_arena(spec, config)
    if config.cube:
        _add_cube(spec, config)
    return spec.compile()
