"""Estimation: what the controller learns of its contacts and its cube while it runs.

- :class:`MomentumObserver`: the external joint torque from q, dq and the applied torque;
- :class:`ContactForceEstimator`: each fingertip's force from it (and the scalar sensor);
- :class:`MassEstimator`: the held cube's mass;
- :class:`FrictionEstimator`: the friction coefficient the grasp plans with.

None of them imports a simulator.
"""

from handqp.estimation.contact_forces import (
    ContactForceEstimator,
    fuse_normal_force,
    tip_forces_from_torque,
)
from handqp.estimation.friction_estimator import FrictionEstimator, FrictionSettings
from handqp.estimation.mass_estimator import MassEstimator, MassSettings
from handqp.estimation.momentum_observer import MomentumObserver, momentum_residual

__all__ = [
    "ContactForceEstimator",
    "FrictionEstimator",
    "FrictionSettings",
    "MassEstimator",
    "MassSettings",
    "MomentumObserver",
    "fuse_normal_force",
    "momentum_residual",
    "tip_forces_from_torque",
]
