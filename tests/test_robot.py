"""Robot models: reduction, continuous joints, kinematics against pinocchio, errors."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import ikkt
from ikkt.robots import PANDA_JOINTS, panda, pr2_right_arm, robots_dir


def test_panda_reduced_model() -> None:
    r = panda()
    assert r.n == 7 and r.joint_names == PANDA_JOINTS
    assert np.all(np.isfinite(r.lower)) and np.all(r.lower < r.upper)
    assert np.all((r.home >= r.lower) & (r.home <= r.upper))


def test_panda_kinematics_equal_full_pinocchio_model() -> None:
    """FK of the reduced model equals the full URDF model with the fingers at their value."""
    r = panda(finger_width=0.04)
    full = pin.buildModelFromUrdf(str(robots_dir() / "panda_description/urdf/panda.urdf"))
    data = full.createData()
    rng = np.random.default_rng(0)
    for _ in range(3):
        x = r.random_configuration(rng)
        q = np.concatenate([x, [0.02, 0.02]])
        pin.framesForwardKinematics(full, data, q)
        fid = full.getFrameId("panda_hand_tcp")
        p, R = r.frame_pose(x, "panda_hand_tcp")
        np.testing.assert_allclose(p, data.oMf[fid].translation, atol=1e-12)
        np.testing.assert_allclose(R, data.oMf[fid].rotation, atol=1e-12)


def test_pr2_continuous_joints_are_plain_angles() -> None:
    r = pr2_right_arm()
    assert r.n == 7
    assert list(np.flatnonzero(r.continuous)) == [4, 6]
    assert np.isinf(r.lower[4]) and np.isinf(r.upper[6])
    x = r.home.copy()
    q = r.configuration(x + np.array([0, 0, 0, 0, 0.3, 0, -0.2]))
    assert r.model.nq == 9
    j = r.model.joints[r.model.getJointId("r_forearm_roll_joint")]
    np.testing.assert_allclose(q[j.idx_q : j.idx_q + 2], [np.cos(0.3), np.sin(0.3)])
    # 2π periodicity
    p1, _ = r.frame_pose(x, "r_gripper_tool_frame")
    p2, _ = r.frame_pose(x + 2 * np.pi * np.array([0, 0, 0, 0, 1, 0, 1]), "r_gripper_tool_frame")
    np.testing.assert_allclose(p1, p2, atol=1e-12)


def test_frame_jacobian_is_derivative_of_position() -> None:
    r = pr2_right_arm()
    x = r.random_configuration(np.random.default_rng(1))
    J = r.frame_jacobian(x, "r_gripper_tool_frame")
    eps = 1e-6
    fd = np.empty((3, r.n))
    for i in range(r.n):
        d = np.zeros(r.n)
        d[i] = eps
        fd[:, i] = (
            r.frame_pose(x + d, "r_gripper_tool_frame")[0]
            - r.frame_pose(x - d, "r_gripper_tool_frame")[0]
        ) / (2 * eps)
    np.testing.assert_allclose(J[:3], fd, atol=1e-8)


def test_inverse_dynamics_derivatives() -> None:
    r = panda()
    rng = np.random.default_rng(2)
    x, v, a = r.random_configuration(rng), rng.standard_normal(7), rng.standard_normal(7)
    tau, dq, dv, da = r.inverse_dynamics_derivatives(x, v, a)
    np.testing.assert_allclose(tau, r.inverse_dynamics(x, v, a), atol=1e-10)
    np.testing.assert_allclose(da, da.T, atol=1e-12)  # the mass matrix, symmetrised
    eps = 1e-6
    for i in range(7):
        d = np.zeros(7)
        d[i] = eps
        fd = (r.inverse_dynamics(x, v, a + d) - r.inverse_dynamics(x, v, a - d)) / (2 * eps)
        np.testing.assert_allclose(da[:, i], fd, atol=1e-6)


def test_locked_joint_values_move_the_arm() -> None:
    low = pr2_right_arm(torso_height=0.0)
    high = pr2_right_arm(torso_height=0.3)
    p0, _ = low.frame_pose(low.home, "r_gripper_tool_frame")
    p1, _ = high.frame_pose(high.home, "r_gripper_tool_frame")
    np.testing.assert_allclose(p1 - p0, [0, 0, 0.3], atol=1e-9)


def test_errors_name_the_cause(tmp_path) -> None:
    urdf = robots_dir() / "panda_description/urdf/panda.urdf"
    with pytest.raises(ikkt.RobotModelError, match="does not exist"):
        ikkt.Robot.from_urdf(tmp_path / "nope.urdf")
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name=")
    with pytest.raises(ikkt.RobotModelError, match="cannot parse"):
        ikkt.Robot.from_urdf(bad)
    with pytest.raises(ikkt.UnknownJointError, match="panda_joint0"):
        ikkt.Robot.from_urdf(urdf, joints=["panda_joint0"])
    with pytest.raises(ikkt.InvalidInputError, match="kinematic-tree order"):
        ikkt.Robot.from_urdf(urdf, joints=["panda_joint2", "panda_joint1"])
    r = panda()
    with pytest.raises(ikkt.UnknownFrameError, match="did you mean"):
        r.frame_id("panda_hand_tpc")
    with pytest.raises(ikkt.InvalidInputError, match="shape"):
        r.frame_pose(np.zeros(6), "panda_hand")
    with pytest.raises(ikkt.UnknownJointError):
        r.joint_index("elbow")


def test_unknown_names_are_catchable_as_keyerror_and_ikkt_error() -> None:
    r = panda()
    with pytest.raises(KeyError):
        r.frame_id("nope")
    with pytest.raises(ikkt.IkktError):
        r.frame_id("nope")


@pytest.mark.parametrize("make", [panda, pr2_right_arm])
def test_vectorised_kinematics_equal_pinocchio(make) -> None:
    r = make()
    assert r.kinematics_backend == "vectorised"
    rng = np.random.default_rng(3)
    xs = np.stack([r.random_configuration(rng) for _ in range(6)])
    xs[:, r.continuous] += 7.0  # beyond 2π on continuous joints
    names = [f for f in r.frame_names if not f.startswith("universe")][
        :: max(1, len(r.frame_names) // 25)
    ]
    fast = r.frame_kinematics(xs, names)
    ref = r.frame_kinematics(xs, names, method="pinocchio")
    np.testing.assert_allclose(fast.position, ref.position, atol=1e-12)
    np.testing.assert_allclose(fast.rotation, ref.rotation, atol=1e-12)
    np.testing.assert_allclose(fast.jacobian, ref.jacobian, atol=1e-12)


@pytest.mark.parametrize("make", [panda, pr2_right_arm])
def test_single_pose_and_jacobian_skip_the_batched_chain(make, monkeypatch) -> None:
    """frame_pose / frame_jacobian (what a CustomFeature's fn calls at every time step) answer
    from pinocchio's one-configuration kinematics (~10 µs), not the batched chain that pays its
    numpy overhead per joint (~0.4 ms for one configuration); same numbers to 1e-12."""
    from ikkt.robot.kinematics import ChainKinematics

    r = make()
    rng = np.random.default_rng(4)
    xs = np.stack([r.random_configuration(rng) for _ in range(4)])
    xs[:, r.continuous] += 7.0
    frames = [r.joint_names[-1].replace("_joint", "_link"), r.frame_names[-1]]
    frames = [f for f in frames if f in r.frame_names]
    ref = r.frame_kinematics(xs, frames)

    def no_chain(*args, **kwargs):
        raise AssertionError("frame_pose ran the batched chain for one configuration")

    monkeypatch.setattr(ChainKinematics, "frames", no_chain)
    for k, x in enumerate(xs):
        for f, frame in enumerate(frames):
            p, R = r.frame_pose(x, frame)
            np.testing.assert_allclose(p, ref.position[k, f], atol=1e-12)
            np.testing.assert_allclose(R, ref.rotation[k, f], atol=1e-12)
            J = r.frame_jacobian(x, frame)
            np.testing.assert_allclose(J, ref.jacobian[k, f], atol=1e-12)
    p[0] += 1.0  # the results are copies, not views of the shared pinocchio data
    assert r.frame_pose(xs[-1], frames[-1])[0][0] == pytest.approx(ref.position[-1, -1, 0])


# ------------------------------------------------------------------------------ mimic joints
def test_mimic_joints_are_not_moving_joints_and_a_moving_master_is_warned(caplog) -> None:
    """panda.urdf's second finger mimics the first: by default it is not a degree of freedom
    (it moved on its own before), and the held mimic joint of a moving master is named."""
    urdf = robots_dir() / "panda_description/urdf/panda.urdf"
    with caplog.at_level("WARNING", logger="ikkt.robot"):
        r = ikkt.Robot.from_urdf(urdf)
    assert "panda_finger_joint1" in r.joint_names
    assert "panda_finger_joint2" not in r.joint_names
    said = " ".join(m.getMessage() for m in caplog.records)
    assert "panda_finger_joint1 moves" in said and "panda_finger_joint2" in said
    caplog.clear()
    with caplog.at_level("WARNING", logger="ikkt.robot"):
        panda()  # both fingers locked: nothing to warn about
    assert not caplog.records


def test_a_mimic_joint_of_a_held_master_follows_it() -> None:
    """Talos's gripper: six joints mimic gripper_left_joint (multiplier ±1). Holding the master
    at −0.5 puts them at ∓0.5 (clipped into their limits), as if each were locked there."""
    urdf = robots_dir() / "talos_data/robots/talos_full_v2.urdf"
    arm = [f"arm_left_{i}_joint" for i in range(1, 8)]
    held = ikkt.Robot.from_urdf(urdf, joints=arm, locked={"gripper_left_joint": -0.5})
    from pathlib import Path

    from ikkt.robot.mimic import mimic_joints

    full = pin.buildModelFromUrdf(str(urdf))
    values = {"gripper_left_joint": -0.5}
    for name, mm in mimic_joints(Path(urdf)).items():
        if mm.master == "gripper_left_joint":
            j = full.joints[full.getJointId(name)]
            lo, hi = full.lowerPositionLimit[j.idx_q], full.upperPositionLimit[j.idx_q]
            values[name] = float(np.clip(mm.multiplier * -0.5 + mm.offset, lo, hi))
    assert len(values) == 7 and any(
        v != 0.0 for k, v in values.items() if k != "gripper_left_joint"
    )
    explicit = ikkt.Robot.from_urdf(urdf, joints=arm, locked=values)
    q = np.zeros(7)
    for frame in ("gripper_left_fingertip_1_link", "gripper_left_fingertip_3_link"):
        np.testing.assert_allclose(held.frame_pose(q, frame)[0], explicit.frame_pose(q, frame)[0])
    free = ikkt.Robot.from_urdf(
        urdf,
        joints=arm,
        locked={
            "gripper_left_joint": -0.5,
            **{k: 0.0 for k in values if k != "gripper_left_joint"},
        },
    )
    moved = np.abs(
        held.frame_pose(q, "gripper_left_fingertip_1_link")[0]
        - free.frame_pose(q, "gripper_left_fingertip_1_link")[0]
    ).max()
    assert moved > 1e-3  # the mimic value matters: it is not the old "0, clipped"
