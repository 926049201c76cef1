"""Ready-made hands: the TriFingerPro and TriFingerEdu from ``robot-properties-fingers``.

The URDFs' effort and velocity limits (1000) are placeholders; the real limits are set
here. TriFingerPro: 0.396 N m (the platform's clip,
:data:`handqp.rrc.world.TORQUE_CLIP`), 10 rad/s, joints [-0.33, 0, -2.7] .. [1.0, 1.57,
0] per finger, default pose [0, 0.9, -1.7] per finger.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from robot_properties_fingers import get_urdf_base_path

from handqp.hand_model import HandModel
from handqp.rrc.world import TORQUE_CLIP

__all__ = [
    "TRIFINGERPRO_DEFAULT_POSE",
    "TRIFINGERPRO_TORQUE_LIMIT",
    "trifingeredu",
    "trifingerpro",
    "urdf_path",
]

TRIFINGER_TIPS = ("finger_tip_link_0", "finger_tip_link_120", "finger_tip_link_240")
TRIFINGERPRO_TORQUE_LIMIT = TORQUE_CLIP
"""The TriFingerPro's joint torque limit: the platform's clip [N m]."""
TRIFINGERPRO_VELOCITY_LIMIT = 10.0  # [rad/s]
TRIFINGERPRO_DEFAULT_POSE = np.tile([0.0, 0.9, -1.7], 3)
TRIFINGEREDU_TORQUE_LIMIT = 0.36  # [N m], trifinger_simulation's value for the Edu motors
TRIFINGEREDU_DEFAULT_POSE = np.tile([0.0, 0.9, -1.7], 3)


def urdf_path(kind: str = "pro") -> Path:
    """Path of the installed TriFinger URDF: ``kind`` is "pro" or "edu"."""
    if kind not in ("pro", "edu"):
        raise ValueError(f"kind must be 'pro' or 'edu', got {kind!r}")
    return get_urdf_base_path(kind) / f"trifinger{kind}.urdf"


def _trifinger(
    kind: str, limits: dict[str, object], q_default: np.ndarray, overrides: dict[str, object]
) -> HandModel:
    """The TriFinger ``kind`` ("pro" or "edu") from its URDF with ``limits`` (keyword
    arguments of :meth:`HandModel.from_urdf`), ``overrides`` replacing them."""
    hand = HandModel.from_urdf(urdf_path(kind), TRIFINGER_TIPS, **{**limits, **overrides})
    hand.q_default = q_default
    return hand


def trifingerpro(**overrides: object) -> HandModel:
    """The TriFingerPro with its real limits; keyword arguments override them."""
    limits: dict[str, object] = {
        "q_min": np.tile([-0.33, 0.0, -2.7], 3),
        "q_max": np.tile([1.0, 1.57, 0.0], 3),
        "v_max": TRIFINGERPRO_VELOCITY_LIMIT,
        "tau_max": TRIFINGERPRO_TORQUE_LIMIT,
        "tip_radius": 0.01,
        "name": "trifingerpro",
    }
    return _trifinger("pro", limits, TRIFINGERPRO_DEFAULT_POSE, overrides)


def trifingeredu(**overrides: object) -> HandModel:
    """The TriFingerEdu with its motor limits; keyword arguments override them."""
    limits: dict[str, object] = {
        "v_max": TRIFINGERPRO_VELOCITY_LIMIT,
        "tau_max": TRIFINGEREDU_TORQUE_LIMIT,
        "tip_radius": 0.0095,
        "name": "trifingeredu",
    }
    return _trifinger("edu", limits, TRIFINGEREDU_DEFAULT_POSE, overrides)
