"""The whole-hand controller as the benchmark runs it (configuration wholehand-triangle)."""

import handqp
from handqp.control.controller import make_controller
from handqp.rrc.world import JOINT_DAMPING


def build() -> handqp.HandController:
    """The TriFingerPro (its torque limit is the platform's 0.396 N m clip), the
    whole-hand QP with the object-level carry, the triangle grasp, no sub-goal
    interpolation (the carry's speed cap shapes the reference) and the official
    simulator's joint damping [N m s/rad] in the plan."""
    hand = handqp.trifingerpro()
    return make_controller(
        hand,
        inner="wholehand",
        grasp="triangle",
        interpolation="none",
        joint_damping=JOINT_DAMPING,
    )


if __name__ == "__main__":
    print(build().inner)
