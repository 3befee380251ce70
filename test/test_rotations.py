"""Rotation helpers against hand-computed values (every branch of matrix -> quaternion)."""

import math

import numpy as np
import pytest
import torch

from hmppi_ros.core.rotations import (
    matrix_to_quat, quat_angle, quat_to_matrix, quat_to_rpy, quat_to_yaw, rotation_angle,
    rotation_angle_torch, rpy_to_quat, wrap_angle, wrap_angle_torch, yaw_to_quat)

S = math.sqrt(0.5)

# (quaternion xyzw, its matrix written out by hand)
CASES = [
    ((0.0, 0.0, 0.0, 1.0), np.eye(3)),                                  # identity, trace 3
    ((0.0, 0.0, S, S), [[0, -1, 0], [1, 0, 0], [0, 0, 1]]),             # +90 deg about z
    ((S, 0.0, 0.0, S), [[1, 0, 0], [0, 0, -1], [0, 1, 0]]),             # +90 deg about x
    ((1.0, 0.0, 0.0, 0.0), [[1, 0, 0], [0, -1, 0], [0, 0, -1]]),        # 180 about x (trace -1)
    ((0.0, 1.0, 0.0, 0.0), [[-1, 0, 0], [0, 1, 0], [0, 0, -1]]),        # 180 about y
    ((0.0, 0.0, 1.0, 0.0), [[-1, 0, 0], [0, -1, 0], [0, 0, 1]]),        # 180 about z
    ((S, S, 0.0, 0.0), [[0, 1, 0], [1, 0, 0], [0, 0, -1]]),             # 180 about (x+y)/sqrt2
    ((0.5, 0.5, 0.5, 0.5), [[0, 0, 1], [1, 0, 0], [0, 1, 0]]),          # 120 deg about (1,1,1)
]


@pytest.mark.parametrize('q, r', CASES)
def test_quat_to_matrix_by_hand(q, r):
    np.testing.assert_allclose(quat_to_matrix(q), r, atol=1e-12)


@pytest.mark.parametrize('q, r', CASES)
def test_matrix_to_quat_by_hand(q, r):
    got = matrix_to_quat(r)
    want = np.asarray(q)
    np.testing.assert_allclose(got, want, atol=1e-12)


def test_trace_negative_branches_each_largest_diagonal():
    # 150 deg about x, y and z: trace = 1 + 2 cos 150 < 0, the largest diagonal picks the branch
    a = math.radians(150.0)
    c, s = math.cos(a / 2), math.sin(a / 2)
    for axis in range(3):
        q = np.zeros(4)
        q[axis] = s
        q[3] = c
        r = quat_to_matrix(q)
        assert np.trace(r) < 0
        assert int(np.argmax(np.diag(r))) == axis
        np.testing.assert_allclose(matrix_to_quat(r), q, atol=1e-12)


def test_negative_w_gives_same_matrix_and_canonical_quat():
    q = np.array([0.1, -0.2, 0.3, -0.9])
    q_n = q / np.linalg.norm(q)
    np.testing.assert_allclose(quat_to_matrix(q), quat_to_matrix(-q), atol=1e-12)
    np.testing.assert_allclose(matrix_to_quat(quat_to_matrix(q)), -q_n, atol=1e-12)
    assert quat_angle(q, -q) == pytest.approx(0.0, abs=1e-7)


def test_unnormalised_quaternion_is_normalised():
    np.testing.assert_allclose(quat_to_matrix((0.0, 0.0, 2.0, 2.0)), CASES[1][1], atol=1e-12)


@pytest.mark.parametrize('bad', [(0.0, 0.0, 0.0, 0.0), (float('nan'), 0, 0, 1), (1.0, 0.0, 0.0)])
def test_bad_quaternion_is_rejected(bad):
    with pytest.raises(ValueError):
        quat_to_matrix(bad)


def test_batched_quat_to_matrix():
    qs = np.array([c[0] for c in CASES])
    rs = quat_to_matrix(qs)
    assert rs.shape == (len(CASES), 3, 3)
    np.testing.assert_allclose(rs[3], CASES[3][1], atol=1e-12)


def test_rotation_angle_by_hand():
    rz90 = np.asarray(CASES[1][1], dtype=float)
    assert rotation_angle(np.eye(3), rz90) == pytest.approx(math.pi / 2)
    assert rotation_angle(np.eye(3), CASES[3][1]) == pytest.approx(math.pi)
    assert rotation_angle(rz90, rz90) == pytest.approx(0.0, abs=1e-7)
    # 120 deg about (1, 1, 1)
    assert rotation_angle(np.eye(3), CASES[7][1]) == pytest.approx(2 * math.pi / 3)


def test_quat_angle_by_hand():
    assert quat_angle((0, 0, 0, 1), (0, 0, S, S)) == pytest.approx(math.pi / 2)
    assert quat_angle((0, 0, 0, 1), (1, 0, 0, 0)) == pytest.approx(math.pi)
    a = quat_angle([(0, 0, 0, 1), (0, 0, 0, 1)], [(0, 0, S, S), (0, 0, 0, -1)])
    np.testing.assert_allclose(a, [math.pi / 2, 0.0], atol=1e-7)


def test_rpy_to_quat_by_hand():
    np.testing.assert_allclose(rpy_to_quat(0.0, 0.0, math.pi / 2), (0, 0, S, S), atol=1e-12)
    np.testing.assert_allclose(rpy_to_quat(math.pi / 2, 0.0, 0.0), (S, 0, 0, S), atol=1e-12)
    np.testing.assert_allclose(rpy_to_quat(math.pi, 0.0, 0.0), (1, 0, 0, 0), atol=1e-12)
    # fixed axes: roll 90 then yaw 90 -> R = Rz(90) Rx(90) = [[0,0,1],[1,0,0],[0,1,0]]
    np.testing.assert_allclose(quat_to_matrix(rpy_to_quat(math.pi / 2, 0.0, math.pi / 2)),
                               CASES[7][1], atol=1e-12)
    np.testing.assert_allclose(quat_to_rpy(rpy_to_quat(0.1, -0.2, 0.3)), (0.1, -0.2, 0.3),
                               atol=1e-12)


def test_yaw_helpers():
    np.testing.assert_allclose(yaw_to_quat(math.pi / 2), (0, 0, S, S), atol=1e-12)
    assert quat_to_yaw((0, 0, S, S)) == pytest.approx(math.pi / 2)
    assert quat_to_yaw(rpy_to_quat(0.3, 0.2, -2.5)) == pytest.approx(-2.5)


def test_wrap_angle():
    np.testing.assert_allclose(wrap_angle([math.pi, -math.pi, 3 * math.pi / 2, 0.1, -7.0]),
                               [-math.pi, -math.pi, -math.pi / 2, 0.1, -7.0 + 2 * math.pi],
                               atol=1e-12)
    t = wrap_angle_torch(torch.tensor([math.pi, 3 * math.pi / 2, -7.0], dtype=torch.float64))
    np.testing.assert_allclose(t.numpy(), [-math.pi, -math.pi / 2, -7.0 + 2 * math.pi],
                               atol=1e-12)


def test_rotation_angle_torch_batched():
    r = torch.tensor(np.array([np.eye(3), CASES[1][1], CASES[3][1]]), dtype=torch.float64)
    a = rotation_angle_torch(torch.eye(3, dtype=torch.float64), r)
    np.testing.assert_allclose(a.numpy(), [0.0, math.pi / 2, math.pi], atol=1e-6)
