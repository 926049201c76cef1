"""handqp: quadratic-program control of multi-finger robot hands.

The first hand is the TriFingerPro (:func:`handqp.hands.trifingerpro`), the first job
the Real Robot Challenge 2021 cube-trajectory task (:mod:`handqp.rrc`). What a user
needs is exported here::

    import handqp

    hand = handqp.trifingerpro()
    controller = handqp.make_controller(hand, inner="qp", grasp="triangle")

- hands: :func:`trifingerpro`, :func:`trifingeredu`, :class:`HandModel`,
  :class:`HandState`;
- controllers: :func:`make_controller`, :class:`HandController`, the inner maps
  :class:`PseudoInverseInnerMap`, :class:`QPInnerMap`, :class:`WholeHandInnerMap`, the
  outer loops :class:`OuterLoop`, :class:`ObjectOuterLoop` and their settings
  (:class:`StateMachineConfig`, :class:`PIDGains`, :class:`TipGains`,
  :class:`ObjectGains`, :class:`SlipSettings`, :class:`CubeEstimator`,
  :class:`ForceClosure`);
- grasps: :class:`Grasp`, :class:`TriangleGrasp`, :class:`ThreeJawChuckGrasp`,
  :class:`PerimeterGrasp`;
- the task: :class:`Observation`, :class:`Trajectory`, :func:`sample_trajectory`;
- errors: :class:`HandQPError`.

Each name is imported on first use (module ``__getattr__``), so ``import handqp`` is
quick and loads no compiled code. The simulator lives in :mod:`handqp.sim`; nothing
here imports MuJoCo.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from handqp.errors import HandQPError

if TYPE_CHECKING:
    from handqp.control.carry import ObjectGains
    from handqp.control.controller import HandController, make_controller
    from handqp.control.cube_estimator import CubeEstimator
    from handqp.control.force_closure import ForceClosure
    from handqp.control.grasps import Grasp, PerimeterGrasp, ThreeJawChuckGrasp, TriangleGrasp
    from handqp.control.object_outer_loop import ObjectOuterLoop
    from handqp.control.outer_loop import OuterLoop
    from handqp.control.phases import StateMachineConfig
    from handqp.control.pid import PIDGains
    from handqp.control.pseudo_inverse import PseudoInverseInnerMap
    from handqp.control.qp_inner_map import QPInnerMap
    from handqp.control.slip import SlipSettings
    from handqp.control.tip_pd import TipGains
    from handqp.control.wholehand_inner_map import WholeHandInnerMap
    from handqp.hand_model import HandModel
    from handqp.hand_state import HandState
    from handqp.hands import trifingeredu, trifingerpro
    from handqp.observation import Observation
    from handqp.rrc.trajectory import Trajectory, sample_trajectory

__version__ = "0.1.0"

_HOME: dict[str, str] = {
    "HandModel": "handqp.hand_model",
    "HandState": "handqp.hand_state",
    "trifingeredu": "handqp.hands",
    "trifingerpro": "handqp.hands",
    "HandController": "handqp.control.controller",
    "make_controller": "handqp.control.controller",
    "PseudoInverseInnerMap": "handqp.control.pseudo_inverse",
    "QPInnerMap": "handqp.control.qp_inner_map",
    "WholeHandInnerMap": "handqp.control.wholehand_inner_map",
    "OuterLoop": "handqp.control.outer_loop",
    "ObjectOuterLoop": "handqp.control.object_outer_loop",
    "ObjectGains": "handqp.control.carry",
    "StateMachineConfig": "handqp.control.phases",
    "PIDGains": "handqp.control.pid",
    "TipGains": "handqp.control.tip_pd",
    "SlipSettings": "handqp.control.slip",
    "CubeEstimator": "handqp.control.cube_estimator",
    "ForceClosure": "handqp.control.force_closure",
    "Grasp": "handqp.control.grasps",
    "TriangleGrasp": "handqp.control.grasps",
    "ThreeJawChuckGrasp": "handqp.control.grasps",
    "PerimeterGrasp": "handqp.control.grasps",
    "Observation": "handqp.observation",
    "Trajectory": "handqp.rrc.trajectory",
    "sample_trajectory": "handqp.rrc.trajectory",
}
"""The module each lazily exported name is defined in."""

__all__ = [
    "CubeEstimator",
    "ForceClosure",
    "Grasp",
    "HandController",
    "HandModel",
    "HandQPError",
    "HandState",
    "ObjectGains",
    "ObjectOuterLoop",
    "Observation",
    "OuterLoop",
    "PIDGains",
    "PerimeterGrasp",
    "PseudoInverseInnerMap",
    "QPInnerMap",
    "SlipSettings",
    "StateMachineConfig",
    "ThreeJawChuckGrasp",
    "TipGains",
    "Trajectory",
    "TriangleGrasp",
    "WholeHandInnerMap",
    "__version__",
    "make_controller",
    "sample_trajectory",
    "trifingeredu",
    "trifingerpro",
]


def __getattr__(name: str) -> object:
    """Import an exported name from its module on first use (then cache it here)."""
    home = _HOME.get(name)
    if home is None:
        raise AttributeError(f"module 'handqp' has no attribute {name!r}")
    value = getattr(importlib.import_module(home), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_HOME))
