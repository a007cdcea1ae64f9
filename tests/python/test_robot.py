"""Robot model and kinematics through the Python API."""

import numpy as np
import pytest

import rrnn

ALPHA = np.array([0, -np.pi / 2, np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, np.pi / 2])
D = np.array([0.36, 0, 0.42, 0, 0.40, 0, 0.126])


def mdh_forward(q):
    """Independent modified-DH model (Craig): RotX(alpha) RotZ(theta) TransZ(d), a = 0."""
    T = np.eye(4)
    for a, d, t in zip(ALPHA, D, q):
        ca, sa, ct, st = np.cos(a), np.sin(a), np.cos(t), np.sin(t)
        A = np.array(
            [
                [ct, -st, 0, 0],
                [st * ca, ct * ca, -sa, -sa * d],
                [st * sa, ct * sa, ca, ca * d],
                [0, 0, 0, 1],
            ]
        )
        T = T @ A
    return T


def random_q(robot, rng, m):
    lo, hi = robot.position_limits
    return rng.uniform(lo, hi, size=(m, robot.n_joints))


ONE_JOINT = """<robot name="one"><link name="base"/><link name="arm"/><link name="tip"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="arm"/>
    <origin xyz="0 0 0.5" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" velocity="2" effort="1"/></joint>
  <joint name="tool" type="fixed"><parent link="arm"/><child link="tip"/>
    <origin xyz="0.3 0 0" rpy="0 0 0"/></joint></robot>"""

TWO_JOINT = """<robot name="two"><link name="base"/><link name="l1"/><link name="tip"/>
  <joint name="shoulder" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="0 1 0"/><limit lower="-3" upper="3" velocity="1" effort="1"/></joint>
  <joint name="elbow" type="revolute"><parent link="l1"/><child link="tip"/>
    <origin xyz="0 0 0.7" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" velocity="1" effort="1"/></joint></robot>"""


def test_tip_at_zero(iiwa):
    T = iiwa.forward_kinematics([0] * 7)
    assert T.shape == (4, 4)
    np.testing.assert_allclose(T[:3, 3], [0, 0, 1.306], atol=1e-15)


def test_attributes(iiwa):
    assert iiwa.n_joints == 7
    assert iiwa.joint_names == [f"iiwa_joint_{i}" for i in range(1, 8)]
    assert iiwa.position_limits.shape == (2, 7)
    np.testing.assert_allclose(
        np.degrees(iiwa.position_limits[1]), [170, 120, 170, 120, 170, 120, 175]
    )
    np.testing.assert_allclose(
        np.degrees(iiwa.velocity_limits[1]), [85, 85, 100, 75, 130, 135, 135]
    )
    np.testing.assert_array_equal(iiwa.velocity_limits[0], -iiwa.velocity_limits[1])


def test_forward_matches_modified_dh(iiwa, rng):
    qs = random_q(iiwa, rng, 1000)
    Ts = iiwa.forward_kinematics(qs)
    ref = np.array([mdh_forward(q) for q in qs])
    assert np.max(np.abs(Ts[:, :3, 3] - ref[:, :3, 3])) < 1e-12
    # Orientation: entries of R_ref^T R - I bound the rotation angle to first order.
    rel = np.einsum("mji,mjk->mik", ref[:, :3, :3], Ts[:, :3, :3]) - np.eye(3)
    assert np.max(np.abs(rel)) < 1e-12


def test_jacobian_matches_finite_differences(iiwa, rng):
    h = 1e-6
    for q in random_q(iiwa, rng, 20):
        J = iiwa.jacobian(q)
        T = iiwa.forward_kinematics(q)
        for j in range(7):
            dq = np.zeros(7)
            dq[j] = h
            Tp, Tm = iiwa.forward_kinematics(np.stack([q + dq, q - dq]))
            dp = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
            W = (Tp[:3, :3] - Tm[:3, :3]) / (2 * h) @ T[:3, :3].T
            w = np.array([W[2, 1], W[0, 2], W[1, 0]])
            np.testing.assert_allclose(J[:3, j], dp, atol=1e-7)
            np.testing.assert_allclose(J[3:, j], w, atol=1e-7)


def test_batch_equals_single(iiwa, rng):
    qs = random_q(iiwa, rng, 25)
    Ts, Js = iiwa.forward_kinematics(qs), iiwa.jacobian(qs)
    assert Ts.shape == (25, 4, 4) and Js.shape == (25, 6, 7)
    for q, T, J in zip(qs, Ts, Js):
        np.testing.assert_array_equal(T, iiwa.forward_kinematics(q))
        np.testing.assert_array_equal(J, iiwa.jacobian(q))


def test_link_poses(iiwa):
    q = np.array([0.1, 0.6, -0.2, -1.2, 0.3, 0.8, 0.5])
    poses = iiwa.link_poses(q)
    assert list(poses) == [f"iiwa_link_{i}" for i in range(8)] + ["iiwa_link_ee"]
    np.testing.assert_allclose(poses["iiwa_link_ee"], iiwa.forward_kinematics(q), atol=1e-14)
    np.testing.assert_allclose(poses["iiwa_link_1"][:3, 3], [0, 0, 0.36], atol=1e-15)


def test_one_joint_by_hand():
    robot = rrnn.Robot.from_urdf_string(ONE_JOINT)
    assert robot.n_joints == 1 and robot.tip_link == "tip"
    q = 0.7
    T = robot.forward_kinematics([q])
    np.testing.assert_allclose(T[:3, 3], [0.3 * np.cos(q), 0.3 * np.sin(q), 0.5], atol=1e-15)
    np.testing.assert_allclose(
        robot.jacobian([q])[:, 0], [-0.3 * np.sin(q), 0.3 * np.cos(q), 0, 0, 0, 1], atol=1e-15
    )


def test_two_joint_by_hand():
    robot = rrnn.Robot.from_urdf_string(TWO_JOINT)
    q1, q2 = 0.3, -1.1
    T = robot.forward_kinematics([q1, q2])
    # Rotations about y: the 0.7 m offset along z turns into x = 0.7 sin(q1), z = 0.7 cos(q1).
    np.testing.assert_allclose(T[:3, 3], [0.7 * np.sin(q1), 0, 0.7 * np.cos(q1)], atol=1e-15)
    c, s = np.cos(q1 + q2), np.sin(q1 + q2)
    np.testing.assert_allclose(T[:3, :3], [[c, 0, s], [0, 1, 0], [-s, 0, c]], atol=1e-15)


@pytest.mark.parametrize(
    "bad, shape",
    [([0] * 6, "(6,)"), (np.zeros((3, 5)), "(3, 5)"), (np.zeros((2, 2, 7)), "(2, 2, 7)")],
)
def test_wrong_shape(iiwa, bad, shape):
    for f in (iiwa.forward_kinematics, iiwa.jacobian):
        with pytest.raises(ValueError, match=r"\(7,\) or \(m, 7\)") as err:
            f(bad)
        assert shape in str(err.value)


def test_non_finite(iiwa):
    with pytest.raises(ValueError, match="finite.*entry 3 is nan"):
        iiwa.forward_kinematics([0, 0, 0, np.nan, 0, 0, 0])
    with pytest.raises(ValueError, match="array of numbers"):
        iiwa.jacobian(["a"] * 7)


@pytest.mark.parametrize(
    "xml, base, tip, needle",
    [
        ("<robot name='x'><link name='a'></robot", None, None, "not a valid URDF"),
        (ONE_JOINT, "nope", None, "unknown base link 'nope'"),
        (ONE_JOINT, None, "nada", "unknown tip link 'nada'"),
        (ONE_JOINT, "tip", "base", "not connected"),
        (
            """<robot name="f"><link name="a"/><link name="b"/><joint name="free" type="floating">
       <parent link="a"/><child link="b"/></joint></robot>""",
            None,
            None,
            "'free' is of type floating",
        ),
    ],
)
def test_bad_urdf(xml, base, tip, needle):
    with pytest.raises(rrnn.RrnnError, match=needle):
        rrnn.Robot.from_urdf_string(xml, base=base, tip=tip)


def test_missing_file(tmp_path):
    missing = tmp_path / "none.urdf"
    with pytest.raises(rrnn.RrnnError, match="none.urdf: cannot open"):
        rrnn.Robot.from_urdf(missing)
    assert issubclass(rrnn.RrnnError, ValueError)


def test_version_is_the_one_in_cmakelists():
    """One version, stated once: CMakeLists.txt's project() is what the package reports."""
    import re
    from pathlib import Path

    cmake = (Path(__file__).resolve().parents[2] / "CMakeLists.txt").read_text()
    stated = re.search(r"project\(rrnn VERSION ([0-9.]+)", cmake).group(1)
    assert rrnn.__version__ == stated
