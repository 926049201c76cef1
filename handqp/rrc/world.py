"""The physical constants of the official RRC 2021 world, each defined here only.

The MuJoCo scene (:class:`handqp.sim.SceneConfig`), the grasps, the carry, both QPs,
the slip guard, the force-closure meter and the hand models read them from here. The
values are those of the official simulator (``trifinger_simulation`` 2.0.0 with
PyBullet 3.2.7).

Friction: each surface has a coefficient and a contact's sliding friction is the
product of its two surfaces' coefficients (PyBullet's rule, which the MuJoCo scene
reproduces pair by pair), so the tip-cube pair has
``TIP_FRICTION * CUBE_FRICTION = 0.5``.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "BOUNDARY_FRICTION",
    "CUBE_FRICTION",
    "CUBE_HALF_SIZE",
    "CUBE_INERTIA",
    "CUBE_MASS",
    "CUBE_SIZE",
    "JOINT_DAMPING",
    "LINK_FRICTION",
    "TABLE_FRICTION",
    "TIP_CUBE_FRICTION",
    "TIP_FRICTION",
    "TORQUE_CLIP",
]

CUBE_SIZE: float = 0.065
"""Edge length of the cube [m]."""
CUBE_HALF_SIZE: float = CUBE_SIZE / 2
"""Half the edge length: the cube centre's height when it rests on the table [m]."""
CUBE_MASS: float = 0.094
"""Mass of the cube [kg]."""
CUBE_INERTIA: float = 7.8976e-5
"""Moment of inertia of the cube about each axis through its centre [kg m^2]
(``pybullet.getDynamicsInfo`` of ``ColoredCubeV2``: Bullet computes it from the
collision mesh; the URDF's m a^2 / 6 would be 6.62e-5)."""

CUBE_FRICTION: float = 1.0
"""Friction coefficient of the cube's surface."""
TIP_FRICTION: float = 0.5
"""Friction coefficient of the fingertips' surface."""
LINK_FRICTION: float = 0.5
"""Friction coefficient of the finger links' surface."""
TABLE_FRICTION: float = 1.0
"""Friction coefficient of the table's surface."""
BOUNDARY_FRICTION: float = 0.5
"""Friction coefficient of the arena boundary's surface."""
TIP_CUBE_FRICTION: float = TIP_FRICTION * CUBE_FRICTION
"""Sliding friction of a fingertip on the cube (0.5): what a grasp's friction cones
take."""

TORQUE_CLIP: float = 0.396
"""The platform's joint torque clip (``SimFinger.max_motor_torque``) [N m]."""
JOINT_DAMPING: np.ndarray = np.tile([0.08, 0.08, 0.04], 3)
"""Viscous damping of the TriFingerPro's joints, upper, middle and lower joint of each
finger [N m s/rad] (the platform subtracts it from the commanded torque)."""
JOINT_DAMPING.setflags(write=False)
