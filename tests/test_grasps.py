"""Grasp target geometry: triangle, three-jaw chuck, yaw awareness, perimeter rule."""

from __future__ import annotations

import math

import numpy as np
import pytest

from handqp.control.grasps import (
    PerimeterGrasp,
    ThreeJawChuckGrasp,
    TriangleGrasp,
    cube_yaw,
    rotation_from_quaternion,
)
from handqp.errors import InvalidInput

H = 0.0325
R_TIP = 0.01  # the TriFingerPro's fingertip radius, handqp.trifingerpro().tip_radius [m]
CUBE = np.array([0.03, -0.02, 0.0325])
IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])


def yaw_quaternion(deg: float) -> np.ndarray:
    half = math.radians(deg) / 2
    return np.array([0.0, 0.0, math.sin(half), math.cos(half)])


def angles_deg(points: np.ndarray, centre: np.ndarray) -> np.ndarray:
    d = points - centre
    return np.degrees(np.arctan2(d[:, 1], d[:, 0]))


def check_contacts_on_faces(targets, centre, quaternion):
    """Contacts lie on the faces whose inward unit normals are given, tips r outside."""
    normals = targets.contact_normals
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-15)
    rotation = rotation_from_quaternion(quaternion)
    local = (targets.contact_points - centre) @ rotation
    local_normals = normals @ rotation
    for p, n in zip(local, local_normals, strict=True):
        # the normal is a cube axis and the contact sits on that face, inside it
        axis = int(np.argmax(np.abs(n)))
        assert abs(n[axis]) == pytest.approx(1.0, abs=1e-12)
        assert p[axis] == pytest.approx(-np.sign(n[axis]) * H, abs=1e-12)
        assert np.all(np.abs(p) <= H + 1e-12)
    np.testing.assert_allclose(
        targets.tip_targets, targets.contact_points - R_TIP * normals, atol=1e-15
    )
    # inward: from the contact toward the cube centre
    assert np.all(np.sum((centre - targets.contact_points) * normals, axis=1) > 0)


def test_triangle_above_lowered_geometry():
    t = TriangleGrasp(tip_radius=R_TIP).targets(CUBE, IDENTITY)
    assert t.name == "triangle"
    radius = np.linalg.norm((t.above - CUBE)[:, :2], axis=1)
    np.testing.assert_allclose(radius, 0.052, atol=1e-15)
    np.testing.assert_allclose(angles_deg(t.above, CUBE), [90.0, -30.0, -150.0], atol=1e-12)
    np.testing.assert_allclose(t.above[:, 2], CUBE[2] + 0.065, atol=1e-15)
    np.testing.assert_allclose(t.lowered[:, :2], t.above[:, :2], atol=1e-15)
    np.testing.assert_allclose(t.lowered[:, 2], CUBE[2], atol=1e-15)
    # the seed's literal offsets: 0.0325 * (1.6 * 0.866, -0.8, 2) for finger 120
    np.testing.assert_allclose(t.above[1] - CUBE, H * np.array([1.6 * 0.866, -0.8, 2]), atol=2e-6)


def test_triangle_contacts_and_normals():
    t = TriangleGrasp(tip_radius=R_TIP).targets(CUBE, IDENTITY)
    np.testing.assert_allclose(t.contact_normals, [[0, -1, 0], [-1, 0, 0], [1, 0, 0]], atol=1e-15)
    offside = -(H + R_TIP) * math.tan(math.radians(30.0))  # -0.024537 m
    np.testing.assert_allclose(
        t.contact_points - CUBE,
        [[0.0, H, 0.0], [H, offside, 0.0], [-H, offside, 0.0]],
        atol=1e-15,
    )
    assert offside == pytest.approx(-0.024537, abs=1e-6)
    check_contacts_on_faces(t, CUBE, IDENTITY)
    # the tip at contact lies on the approach line toward the centre
    np.testing.assert_allclose(
        angles_deg(t.tip_targets, CUBE), angles_deg(t.above, CUBE), atol=1e-12
    )


def test_chuck_geometry():
    t = ThreeJawChuckGrasp(tip_radius=R_TIP).targets(CUBE, IDENTITY)
    assert t.name == "three_jaw_chuck"
    d = 0.15 * H  # 4.875 mm
    assert d == pytest.approx(0.0049, abs=1e-4)
    np.testing.assert_allclose(
        t.contact_points - CUBE, [[0, H, 0], [d, -H, 0], [-d, -H, 0]], atol=1e-15
    )
    np.testing.assert_allclose(t.contact_normals, [[0, -1, 0], [0, 1, 0], [0, 1, 0]])
    np.testing.assert_allclose(
        t.above - CUBE, H * np.array([[0, 1.6, 2], [0.15, -1.6, 2], [-0.15, -1.6, 2]]), atol=1e-15
    )
    np.testing.assert_allclose(t.lowered[:, 2], CUBE[2])
    np.testing.assert_allclose(t.tip_targets[:, 1] - CUBE[1], [H + R_TIP, -H - R_TIP, -H - R_TIP])
    check_contacts_on_faces(t, CUBE, IDENTITY)


def test_cube_yaw_reduction():
    assert cube_yaw(yaw_quaternion(30.0)) == pytest.approx(math.radians(30.0))
    assert cube_yaw(yaw_quaternion(75.0)) == pytest.approx(math.radians(-15.0))
    assert cube_yaw(yaw_quaternion(-100.0)) == pytest.approx(math.radians(-10.0))
    # a cube on its side (90 deg about x) then yawed 20 deg: still 20 deg
    roll = np.array([math.sin(math.pi / 4), 0.0, 0.0, math.cos(math.pi / 4)])
    yaw = yaw_quaternion(20.0)
    x1, y1, z1, w1 = yaw
    x2, y2, z2, w2 = roll
    product = np.array(
        [
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        ]
    )
    assert cube_yaw(product) == pytest.approx(math.radians(20.0))


@pytest.mark.parametrize("grasp_cls", [TriangleGrasp, ThreeJawChuckGrasp])
def test_yaw_aware_rotates_with_a_30_degree_cube(grasp_cls):
    quaternion = yaw_quaternion(30.0)
    fixed = grasp_cls(tip_radius=R_TIP).targets(CUBE, IDENTITY)
    aware = grasp_cls(yaw_aware=True, tip_radius=R_TIP).targets(CUBE, quaternion)
    rotation = rotation_from_quaternion(quaternion)
    for name in ("above", "lowered", "contact_points", "tip_targets"):
        np.testing.assert_allclose(
            getattr(aware, name) - CUBE, (getattr(fixed, name) - CUBE) @ rotation.T, atol=1e-15
        )
    np.testing.assert_allclose(aware.contact_normals, fixed.contact_normals @ rotation.T)
    check_contacts_on_faces(aware, CUBE, quaternion)
    # the seed's (yaw-blind) targets do not move with the cube
    blind = grasp_cls(tip_radius=R_TIP).targets(CUBE, quaternion)
    np.testing.assert_allclose(blind.above, fixed.above)


def test_yaw_aware_triangle_angles_at_30_degrees():
    t = TriangleGrasp(yaw_aware=True, tip_radius=R_TIP).targets(CUBE, yaw_quaternion(30.0))
    np.testing.assert_allclose(angles_deg(t.above, CUBE), [120.0, 0.0, -120.0], atol=1e-12)
    np.testing.assert_allclose(
        t.contact_normals[0], [math.sin(math.radians(30)), -math.cos(math.radians(30)), 0.0]
    )


def test_perimeter_switch():
    rule = PerimeterGrasp(ThreeJawChuckGrasp(tip_radius=R_TIP))
    assert rule.radius == 0.12
    assert isinstance(rule.outer, TriangleGrasp)
    inside = np.array([0.08, 0.08, H])  # 0.113 m from the centre
    outside = np.array([0.09, 0.08, H])  # 0.1204 m
    assert isinstance(rule.choose(inside, IDENTITY), ThreeJawChuckGrasp)
    assert isinstance(rule.choose(outside, IDENTITY), TriangleGrasp)
    assert rule.targets(inside, IDENTITY).name == "three_jaw_chuck"
    assert rule.targets(outside, IDENTITY).name == "triangle"
    custom = PerimeterGrasp(
        TriangleGrasp(tip_radius=R_TIP), ThreeJawChuckGrasp(tip_radius=R_TIP), radius=0.05
    )
    assert custom.targets(np.array([0.06, 0.0, H]), IDENTITY).name == "three_jaw_chuck"


def test_rotation_from_quaternion():
    rotation = rotation_from_quaternion(yaw_quaternion(90.0))
    np.testing.assert_allclose(rotation @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(rotation_from_quaternion(2 * IDENTITY), np.eye(3))
    with pytest.raises(InvalidInput):
        rotation_from_quaternion(np.zeros(4))
    with pytest.raises(InvalidInput):
        rotation_from_quaternion(np.array([0.0, 0.0, 1.0]))


def test_grasp_validation():
    with pytest.raises(InvalidInput):
        TriangleGrasp(yaw_aware=1, tip_radius=R_TIP)  # type: ignore[arg-type]
    with pytest.raises(InvalidInput):
        TriangleGrasp(tip_radius=-0.01)
    with pytest.raises(InvalidInput):
        ThreeJawChuckGrasp(offset=0.04, tip_radius=R_TIP)
    with pytest.raises(InvalidInput):
        PerimeterGrasp("chuck")  # type: ignore[arg-type]
    with pytest.raises(InvalidInput):
        TriangleGrasp(tip_radius=R_TIP).targets(np.array([0.0, np.nan, 0.0]), IDENTITY)


def test_fixed_pattern_is_computed_once_and_not_shared():
    # non-yaw-aware targets reuse the rotated pattern: same values as a fresh grasp,
    # and a caller editing the returned arrays does not change the next targets
    grasp = TriangleGrasp(tip_radius=R_TIP)
    quaternion = np.array([0.0, 0.0, 0.0, 1.0])
    first = grasp.targets(CUBE, quaternion)
    for field in ("above", "lowered", "contact_points", "contact_normals", "tip_targets"):
        getattr(first, field)[:] = np.nan
    again = grasp.targets(CUBE, quaternion)
    fresh = TriangleGrasp(tip_radius=R_TIP).targets(CUBE, quaternion)
    for field in ("above", "lowered", "contact_points", "contact_normals", "tip_targets"):
        assert np.array_equal(getattr(again, field), getattr(fresh, field))
