"""Batched FK: the fused fast path matches pytorch-kinematics and PyBullet to 1e-5."""

import numpy as np
import pytest
import torch

from hmppi_ros.core.config import Q_MAX, Q_MIN
from hmppi_ros.core.robot import PandaKinematics, matrix_to_quat, quat_to_matrix


def random_q(n, dtype=torch.float64):
    lo = torch.tensor(Q_MIN, dtype=dtype)
    hi = torch.tensor(Q_MAX, dtype=dtype)
    return lo + (hi - lo) * torch.rand(n, 7, dtype=dtype)


def test_fast_fk_matches_pytorch_kinematics():
    kin = PandaKinematics(dtype=torch.float64)
    q = random_q(2000)
    p, r = kin.forward(q)
    p_ref, r_ref = kin.forward_reference(q)
    assert (p - p_ref).abs().max() < 1e-5
    assert (r - r_ref).abs().max() < 1e-5


def test_fast_fk_float32_close_to_float64():
    q = random_q(500)
    p64, r64 = PandaKinematics(dtype=torch.float64).forward(q)
    p32, r32 = PandaKinematics().forward(q.float())
    assert (p32.double() - p64).abs().max() < 1e-5
    assert (r32.double() - r64).abs().max() < 1e-5


def test_fast_fk_matches_pybullet():
    pb = pytest.importorskip('pybullet')
    import pybullet_data
    cid = pb.connect(pb.DIRECT)
    try:
        pb.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=cid)
        body = pb.loadURDF('franka_panda/panda.urdf', useFixedBase=True, physicsClientId=cid)
        hand = [pb.getJointInfo(body, j, physicsClientId=cid)[12] for j in
                range(pb.getNumJoints(body, physicsClientId=cid))].index(b'panda_hand')
        kin = PandaKinematics(dtype=torch.float64)
        q = random_q(100)
        p, r = kin.forward(q)
        for i in range(len(q)):
            for j in range(7):
                pb.resetJointState(body, j, float(q[i, j]), physicsClientId=cid)
            st = pb.getLinkState(body, hand, computeForwardKinematics=1, physicsClientId=cid)
            assert np.abs(np.array(st[4]) - p[i].numpy()).max() < 1e-5
            r_pb = np.array(pb.getMatrixFromQuaternion(st[5])).reshape(3, 3)
            assert np.abs(r_pb - r[i].numpy()).max() < 1e-5
    finally:
        pb.disconnect(cid)


def test_mobile_base_composition_eq7():
    kin = PandaKinematics(arm_mount=(0.1, 0.0, 0.34), dtype=torch.float64)
    q = random_q(50)
    base = torch.tensor([[1.0, -2.0, np.pi / 2]], dtype=torch.float64).expand(50, 3)
    p, r = kin.forward(q, base)
    p_arm, r_arm = kin.forward(q)
    rz = torch.tensor([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]], dtype=torch.float64)
    expected_p = (rz @ (p_arm + torch.tensor([0.1, 0.0, 0.34], dtype=torch.float64)).T).T
    expected_p = expected_p + torch.tensor([1.0, -2.0, 0.0], dtype=torch.float64)
    assert (p - expected_p).abs().max() < 1e-12
    assert (r - rz @ r_arm).abs().max() < 1e-12


def test_quaternion_round_trip():
    q = np.array([0.3, -0.5, 0.1, 0.8])
    q /= np.linalg.norm(q)
    back = matrix_to_quat(quat_to_matrix(q))
    assert min(np.abs(back - q).max(), np.abs(back + q).max()) < 1e-12
