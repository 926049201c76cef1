"""The official world's physical constants have one home, handqp.rrc.world."""

from __future__ import annotations

import io
import tokenize
from pathlib import Path

import numpy as np

import handqp
from handqp.rrc import world

ROOT = Path(handqp.__file__).parent

LITERALS = {
    0.065: "cube size",
    0.0325: "cube half size",
    0.094: "cube mass",
    7.8976e-5: "cube inertia",
    0.396: "torque clip",
    0.397: "torque clip with margin",
    0.08: "joint damping",
    0.04: "joint damping",
}


def _number_literals(path: Path) -> list[tuple[int, float]]:
    """(line, value) of each number literal in the code of ``path`` (docstrings and
    comments are not code)."""
    found = []
    for token in tokenize.generate_tokens(io.StringIO(path.read_text()).readline):
        if token.type == tokenize.NUMBER:
            try:
                found.append((token.start[0], float(token.string)))
            except ValueError:  # complex or other literal
                continue
    return found


def test_each_constant_is_a_literal_in_world_only():
    homes: dict[str, list[str]] = {}
    for path in sorted(ROOT.rglob("*.py")):
        for line, value in _number_literals(path):
            if value in LITERALS:
                homes.setdefault(LITERALS[value], []).append(f"{path.relative_to(ROOT)}:{line}")
    world_file = "rrc/world.py"
    elsewhere = {
        name: places
        for name, places in homes.items()
        if any(not place.startswith(world_file) for place in places)
    }
    assert elsewhere == {}
    # the module itself holds each of them (so the scan above can see them)
    assert {"cube size", "cube mass", "cube inertia", "torque clip", "joint damping"} <= set(homes)


def test_every_part_reads_the_world():
    from handqp.constraints import ContactForceCone, FrictionCone
    from handqp.control.force_closure import ForceClosure
    from handqp.control.qp_inner_map import QPInnerMap
    from handqp.control.slip import SlipSettings
    from handqp.control.wholehand_inner_map import WholeHandInnerMap
    from handqp.sim import SceneConfig

    hand = handqp.trifingerpro()
    assert np.all(hand.tau_max == world.TORQUE_CLIP)
    scene = SceneConfig()
    assert scene.pair_friction()["tip-cube"] == world.TIP_CUBE_FRICTION == 0.5
    assert (scene.cube_mass, scene.cube_size, scene.cube_inertia) == (
        world.CUBE_MASS,
        world.CUBE_SIZE,
        world.CUBE_INERTIA,
    )
    assert scene.motor_torque_limit == world.TORQUE_CLIP
    assert FrictionCone().friction == world.TIP_CUBE_FRICTION
    assert ContactForceCone().cone.friction == world.TIP_CUBE_FRICTION
    assert ForceClosure().friction == world.TIP_CUBE_FRICTION
    assert SlipSettings().friction == world.TIP_CUBE_FRICTION
    wholehand = WholeHandInnerMap(hand)
    assert wholehand.cube_mass == world.CUBE_MASS
    np.testing.assert_array_equal(wholehand.cube_inertia, world.CUBE_INERTIA * np.eye(3))
    assert QPInnerMap(hand).friction_cone.friction == world.TIP_CUBE_FRICTION
    assert not world.JOINT_DAMPING.flags.writeable
