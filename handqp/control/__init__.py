"""handqp.control: the outer loop and the inner maps of a hand controller.

One control step is ``observation -> OuterLoop -> CartesianCommand -> inner map ->
tau``. The outer loop (:class:`GraspStateMachine`, a :class:`Grasp`, an
:class:`Interpolator`, :class:`CubePID` and :class:`TipPD`) returns per-finger
Cartesian commands F_i; an inner map turns them into torques, e.g. the seed's
:class:`PseudoInverseInnerMap`,

.. math::

    \\tau = \\mathrm{clip}(h + J^T (J J^T + \\lambda I)^{-1} F).

Everything here is plain numpy: no simulator is imported.
"""

from handqp.control.command import CartesianCommand
from handqp.control.force_closure import ForceClosure
from handqp.control.grasps import (
    Grasp,
    GraspTargets,
    PerimeterGrasp,
    ThreeJawChuckGrasp,
    TriangleGrasp,
)
from handqp.control.inner_map import InnerMap, Status, TorqueResult
from handqp.control.interpolation import (
    Interpolator,
    LinearInterpolation,
    MovingSubgoal,
    NoInterpolation,
)
from handqp.control.outer_loop import OuterLoop
from handqp.control.pid import SEED_SIM_GAINS, CubePID, PIDGains
from handqp.control.pseudo_inverse import PseudoInverseController, PseudoInverseInnerMap
from handqp.control.state_machine import GraspStateMachine, Phase, StateMachineConfig
from handqp.control.tip_pd import (
    SEED_SIM_ALIGN_GAINS,
    SEED_SIM_GOTO_INIT_GAINS,
    SEED_SIM_INTO_GAINS,
    SEED_SIM_LOWER_GAINS,
    TipGains,
    TipPD,
)

__all__ = [
    "SEED_SIM_ALIGN_GAINS",
    "SEED_SIM_GAINS",
    "SEED_SIM_GOTO_INIT_GAINS",
    "SEED_SIM_INTO_GAINS",
    "SEED_SIM_LOWER_GAINS",
    "CartesianCommand",
    "CubePID",
    "ForceClosure",
    "Grasp",
    "GraspStateMachine",
    "GraspTargets",
    "InnerMap",
    "Interpolator",
    "LinearInterpolation",
    "MovingSubgoal",
    "NoInterpolation",
    "OuterLoop",
    "PIDGains",
    "PerimeterGrasp",
    "Phase",
    "PseudoInverseController",
    "PseudoInverseInnerMap",
    "StateMachineConfig",
    "ThreeJawChuckGrasp",
    "TipGains",
    "TipPD",
    "Status",
    "TorqueResult",
    "TriangleGrasp",
]
