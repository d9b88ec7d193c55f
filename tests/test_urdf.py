"""The URDF reader: real vendor URDFs against pinocchio, exact Jacobians, refused files.

The independent reference is pinocchio (PyPI ``pin``) on URDFs shipped by the PyPI
package ``example-robot-data`` (both in the ``test`` extra; nothing is downloaded
here). Pinocchio stores a continuous joint's configuration as ``(cos q, sin q)``.
"""

from __future__ import annotations

import importlib.metadata
import math
import zlib
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from wrenchcal.io import InputError
from wrenchcal.robots import urdf as urdf_module
from wrenchcal.robots.chain import Chain, FixedTransform, Motion, evaluate_chain
from wrenchcal.robots.urdf import chain_from_urdf, rpy_matrix

from chain_helpers import check_jacobian_fd, random_p, random_q


def robots_dir() -> Path:
    """example-robot-data's ``robots`` folder (the package has no Python module since 6.0)."""
    dist = importlib.metadata.distribution("example-robot-data")
    return Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data/robots")))


# name: (URDF below robots/, base_link, sensor_link, number of actuated joints on the chain)
REAL_ARMS = {
    "ur5": ("ur_description/urdf/ur5_robot.urdf", None, "tool0", 6),
    "panda": ("panda_description/urdf/panda.urdf", None, "panda_link8", 7),
    "panda-hand-tcp": ("panda_description/urdf/panda.urdf", "panda_link0", "panda_hand_tcp", 7),
    "panda-finger": ("panda_description/urdf/panda.urdf", None, "panda_leftfinger", 8),  # a prismatic joint
    "panda-link2-to-link8": ("panda_description/urdf/panda.urdf", "panda_link2", "panda_link8", 5),
    "kinova-continuous": ("kinova_description/robots/kinova.urdf", None, "j2s6s200_end_effector", 6),
    "xarm7": ("xarm_description/urdf/xarm7.urdf", None, "link7", 7),
}


@pytest.fixture(scope="module")
def pin():
    return pytest.importorskip("pinocchio", reason="pinocchio (PyPI 'pin', test extra) is the independent reference")








def pin_pose(pin, model, data, chain: Chain, q: np.ndarray, base_link: str | None, sensor_link: str):
    """Pinocchio's pose of ``sensor_link`` in ``base_link`` (or the root) for one chain vector ``q``."""
    qp = pin.neutral(model)
    for joint, value in zip(chain.joints, q):
        jm = model.joints[model.getJointId(joint.name)]
        if jm.nq == 1:
            qp[jm.idx_q] = value
        else:  # continuous: (cos, sin)
            assert jm.nq == 2
            qp[jm.idx_q: jm.idx_q + 2] = [math.cos(value), math.sin(value)]
    pin.framesForwardKinematics(model, data, qp)
    pose = data.oMf[model.getFrameId(sensor_link)]
    if base_link is not None:
        pose = data.oMf[model.getFrameId(base_link)].inverse() * pose
    return pose


# -- real URDFs against pinocchio ---------------------------------------------------


@pytest.mark.parametrize("arm", sorted(REAL_ARMS))
def test_real_urdf_pose_equals_pinocchio(pin, arm):
    rel, base, sensor, n_joints = REAL_ARMS[arm]
    path = robots_dir() / rel
    chain = chain_from_urdf(path, base, sensor, name_for_errors=rel)
    assert len(chain.joints) == n_joints
    assert len(chain.parameters) == 6 * n_joints
    model = pin.buildModelFromUrdf(str(path))
    data = model.createData()
    q = random_q(chain, 40, np.random.default_rng(zlib.crc32(arm.encode())))
    pose = evaluate_chain(chain, q, np.zeros(len(chain.parameters)))
    for i in range(len(q)):
        ref = pin_pose(pin, model, data, chain, q[i], base, sensor)
        np.testing.assert_allclose(pose.rotation[i], ref.rotation, rtol=0, atol=1e-9)
        np.testing.assert_allclose(pose.translation[i], ref.translation, rtol=0, atol=1e-9)


@pytest.mark.parametrize("arm", sorted(REAL_ARMS))
def test_real_urdf_limits_equal_pinocchio(pin, arm):
    rel, base, sensor, _ = REAL_ARMS[arm]
    path = robots_dir() / rel
    chain = chain_from_urdf(path, base, sensor, name_for_errors=rel)
    model = pin.buildModelFromUrdf(str(path))
    for joint in chain.joints:
        jm = model.joints[model.getJointId(joint.name)]
        if jm.nq == 2:
            assert (joint.lower, joint.upper) == (-math.inf, math.inf)
            assert joint.kind == "angle"
        else:
            assert joint.lower == pytest.approx(model.lowerPositionLimit[jm.idx_q], abs=1e-12)
            assert joint.upper == pytest.approx(model.upperPositionLimit[jm.idx_q], abs=1e-12)


def test_joint_kinds_and_order_along_the_chain():
    rel, base, sensor, _ = REAL_ARMS["panda-finger"]
    chain = chain_from_urdf(robots_dir() / rel, base, sensor, name_for_errors=rel)
    assert [j.name for j in chain.joints] == [f"panda_joint{i}" for i in range(1, 8)] + ["panda_finger_joint1"]
    assert [j.kind for j in chain.joints] == ["angle"] * 7 + ["length"]
    assert (chain.joints[-1].lower, chain.joints[-1].upper) == (0.0, 0.04)
    kinova = chain_from_urdf(robots_dir() / REAL_ARMS["kinova-continuous"][0], None, "j2s6s200_end_effector", name_for_errors="kinova")
    assert [math.isinf(j.upper) for j in kinova.joints] == [True, False, False, True, False, True]


def test_error_motions_per_joint():
    rel, base, sensor, _ = REAL_ARMS["ur5"]
    chain = chain_from_urdf(robots_dir() / rel, base, sensor, name_for_errors=rel)
    first = chain.joints[0].name
    names = [p.name for p in chain.parameters[:6]]
    assert names == [f"{first}_{s}" for s in ("dx", "dy", "dz", "rx", "ry", "rz")]
    assert [p.kind for p in chain.parameters[:6]] == ["length"] * 3 + ["angle"] * 3
    assert {p.group for p in chain.parameters[:6]} == {f"joint {first}"}
    assert all(p.nominal == 0.0 for p in chain.parameters)
    # the steps around each joint motion: origin, 6 error motions, joint motion
    index = next(i for i, s in enumerate(chain.steps) if isinstance(s, Motion) and s.joint == 0)
    block = chain.steps[index - 7: index + 1]
    assert isinstance(block[0], FixedTransform)
    assert [(m.kind, m.axis, m.parameter) for m in block[1:7]] == [
        ("translation", (1.0, 0.0, 0.0), 0), ("translation", (0.0, 1.0, 0.0), 1), ("translation", (0.0, 0.0, 1.0), 2),
        ("rotation", (1.0, 0.0, 0.0), 3), ("rotation", (0.0, 1.0, 0.0), 4), ("rotation", (0.0, 0.0, 1.0), 5),
    ]


# -- Jacobian ----------------------------------------------------------------------


@pytest.mark.parametrize("arm", ["ur5", "panda-finger", "kinova-continuous", "xarm7"])
def test_jacobian_matches_finite_differences(arm):
    rel, base, sensor, _ = REAL_ARMS[arm]
    chain = chain_from_urdf(robots_dir() / rel, base, sensor, name_for_errors=rel)
    rng = np.random.default_rng(17)
    check_jacobian_fd(chain, random_q(chain, 6, rng), random_p(chain, rng))


# -- conventions -------------------------------------------------------------------


def test_rpy_is_fixed_axis_roll_pitch_yaw():
    rng = np.random.default_rng(3)
    for roll, pitch, yaw in rng.uniform(-math.pi, math.pi, size=(20, 3)):
        expected = Rotation.from_euler("xyz", [roll, pitch, yaw]).as_matrix()  # extrinsic x, y, z
        np.testing.assert_allclose(rpy_matrix(roll, pitch, yaw), expected, rtol=0, atol=1e-14)


SYNTHETIC = """<?xml version="1.0" encoding="utf-8"?>
<!-- =================================================================== -->
<!-- | This document was autogenerated by xacro from arm.urdf.xacro    | -->
<!-- <xacro:include filename="$(find arm_description)/urdf/arm.xacro"/> -->
<!-- <xacro:arm prefix="${prefix}" joint_limits="${joint_limit_params}"/> -->
<robot name="synthetic" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:property name="pi" value="3.14159"/>
  <material name="grey"><color rgba="0.5 0.5 0.5 1"/></material>
  <link name="world"/>
  <link name="base_link">
    <visual><geometry><mesh filename="package://arm_description/meshes/base.dae"/></geometry></visual>
    <collision><geometry><mesh filename="file:///nonexistent/base.stl" scale="0.001 0.001 0.001"/></geometry></collision>
    <inertial><mass value="4.0"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>
  </link>
  <link name="link1"><visual><geometry><mesh filename="package://missing/link1.obj"/></geometry></visual></link>
  <link name="link2"/>
  <link name="link3"/>
  <link name="flange"/>
  <link name="camera_link"/>
  <joint name="world_joint" type="fixed">
    <parent link="world"/><child link="base_link"/>
    <origin xyz="0.1 0.2 0.3" rpy="0 0 0.5"/>
    <axis xyz="0 0 0"/>
  </joint>
  <joint name="j1" type="continuous">
    <parent link="base_link"/><child link="link1"/>
    <origin xyz="0 0 0.2" rpy="0.1 -0.2 0.3"/>
    <axis xyz="0 0 2"/>
    <limit effort="10" velocity="1" lower="-1" upper="1"/>
    <dynamics damping="0.1"/>
    <safety_controller k_velocity="1"/>
  </joint>
  <joint name="j2" type="prismatic">
    <parent link="link1"/><child link="link2"/>
    <origin xyz="0.3 0 0"/>
    <axis xyz="1 1 0"/>
    <limit effort="10" velocity="1" lower="-0.1" upper="0.25"/>
  </joint>
  <joint name="j3" type="revolute">
    <parent link="link2"/><child link="link3"/>
    <origin rpy="1.5707963267948966 0 0"/>
    <limit effort="10" velocity="1" lower="-2" upper="2"/>
  </joint>
  <joint name="flange_joint" type="fixed">
    <parent link="link3"/><child link="flange"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/>
  </joint>
  <joint name="camera_joint" type="floating">
    <parent link="base_link"/><child link="camera_link"/>
  </joint>
  <transmission name="t1">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="j1"><hardwareInterface>hardware_interface/PositionJointInterface</hardwareInterface></joint>
    <actuator name="m1"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <ros2_control name="arm" type="system">
    <hardware><plugin>mock_components/GenericSystem</plugin></hardware>
    <joint name="j1"><command_interface name="position"/><state_interface name="position"/></joint>
  </ros2_control>
  <gazebo reference="link1"><material>Gazebo/Grey</material></gazebo>
  <gazebo><plugin name="gazebo_ros_control" filename="libgazebo_ros_control.so"/></gazebo>
  <?ignore-me processing instruction?>
</robot>
"""


def _transform(rotation: np.ndarray, translation) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3], t[:3, 3] = rotation, translation
    return t


def test_synthetic_urdf_with_vendor_clutter_loads(tmp_path):
    path = tmp_path / "arm.urdf"
    path.write_text(SYNTHETIC, encoding="utf-8")
    chain = chain_from_urdf(path, None, "flange", name_for_errors="arm.urdf")
    assert [(j.name, j.kind, j.lower, j.upper) for j in chain.joints] == [
        ("j1", "angle", -math.inf, math.inf), ("j2", "length", -0.1, 0.25), ("j3", "angle", -2.0, 2.0)]
    q = np.array([[4.0, 0.2, -1.5], [-7.0, -0.05, 0.3]])
    pose = evaluate_chain(chain, q, np.zeros(len(chain.parameters)))
    axis2 = np.array([1.0, 1.0, 0.0]) / math.sqrt(2.0)
    for i, (a, b, c) in enumerate(q):
        ref = (_transform(Rotation.from_euler("z", 0.5).as_matrix(), [0.1, 0.2, 0.3])
               @ _transform(Rotation.from_euler("xyz", [0.1, -0.2, 0.3]).as_matrix(), [0, 0, 0.2])
               @ _transform(Rotation.from_rotvec([0, 0, a]).as_matrix(), [0, 0, 0])
               @ _transform(np.eye(3), [0.3, 0, 0]) @ _transform(np.eye(3), axis2 * b)
               @ _transform(Rotation.from_euler("x", math.pi / 2).as_matrix(), [0, 0, 0])
               @ _transform(Rotation.from_rotvec([c, 0, 0]).as_matrix(), [0, 0, 0])
               @ _transform(np.eye(3), [0, 0, 0.05]))
        np.testing.assert_allclose(pose.rotation[i], ref[:3, :3], rtol=0, atol=1e-12)
        np.testing.assert_allclose(pose.translation[i], ref[:3, 3], rtol=0, atol=1e-12)


def test_error_parameters_act_in_the_joint_frame_after_the_origin(tmp_path):
    path = tmp_path / "arm.urdf"
    path.write_text(SYNTHETIC, encoding="utf-8")
    chain = chain_from_urdf(path, None, "flange", name_for_errors="arm.urdf")
    moved = tmp_path / "moved.urdf"
    moved.write_text(SYNTHETIC.replace('<origin xyz="0.3 0 0"/>', '<origin xyz="0.31 0 0"/>'), encoding="utf-8")
    moved_chain = chain_from_urdf(moved, None, "flange", name_for_errors="moved.urdf")
    names = [p.name for p in chain.parameters]
    q = random_q(chain, 5, np.random.default_rng(4))
    p = np.zeros(len(names))
    p[names.index("j2_dx")] = 0.01  # j2's origin has no rotation: its frame's x is its parent's x
    a, b = evaluate_chain(chain, q, p), evaluate_chain(moved_chain, q, np.zeros(len(names)))
    np.testing.assert_allclose(a.rotation, b.rotation, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.translation, b.translation, rtol=0, atol=1e-12)
    p[:] = 0.0
    p[names.index("j1_rz")] = 0.01  # j1 turns about its frame's z: the same as a joint offset
    a = evaluate_chain(chain, q, p)
    b = evaluate_chain(chain, q + np.array([0.01, 0.0, 0.0]), np.zeros(len(names)))
    np.testing.assert_allclose(a.rotation, b.rotation, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.translation, b.translation, rtol=0, atol=1e-12)


def test_synthetic_urdf_equals_pinocchio(pin, tmp_path):
    path = tmp_path / "arm.urdf"
    # urdfdom (tinyxml2) refuses the processing instruction; the rest it reads
    text = SYNTHETIC.replace("  <?ignore-me processing instruction?>\n", "")
    path.write_text(text, encoding="utf-8")
    chain = chain_from_urdf(path, "base_link", "flange", name_for_errors="arm.urdf")
    model = pin.buildModelFromUrdf(str(path))
    data = model.createData()
    q = random_q(chain, 10, np.random.default_rng(9))
    pose = evaluate_chain(chain, q, np.zeros(len(chain.parameters)))
    for i in range(len(q)):
        ref = pin_pose(pin, model, data, chain, q[i], "base_link", "flange")
        np.testing.assert_allclose(pose.rotation[i], ref.rotation, rtol=0, atol=1e-9)
        np.testing.assert_allclose(pose.translation[i], ref.translation, rtol=0, atol=1e-9)


# -- refused files -----------------------------------------------------------------

_GOOD_JOINT = """<joint name="j1" type="revolute"><parent link="a"/><child link="b"/>
  <origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-1" upper="1"/></joint>"""


def _robot(body: str) -> str:
    return f'<?xml version="1.0"?>\n<robot name="r">\n<link name="a"/><link name="b"/>\n{body}\n</robot>\n'


_BOMB = """<?xml version="1.0"?>
<!DOCTYPE lolz [
 <!ENTITY lol "lol">
 <!ENTITY lol2 "&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;">
 <!ENTITY lol3 "&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;">
 <!ENTITY lol4 "&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;">
 <!ENTITY lol5 "&lol4;&lol4;&lol4;&lol4;&lol4;&lol4;&lol4;&lol4;&lol4;&lol4;">
 <!ENTITY lol6 "&lol5;&lol5;&lol5;&lol5;&lol5;&lol5;&lol5;&lol5;&lol5;&lol5;">
 <!ENTITY lol7 "&lol6;&lol6;&lol6;&lol6;&lol6;&lol6;&lol6;&lol6;&lol6;&lol6;">
 <!ENTITY lol8 "&lol7;&lol7;&lol7;&lol7;&lol7;&lol7;&lol7;&lol7;&lol7;&lol7;">
 <!ENTITY lol9 "&lol8;&lol8;&lol8;&lol8;&lol8;&lol8;&lol8;&lol8;&lol8;&lol8;">
]>
<robot name="&lol9;"><link name="a"/><link name="b"/>""" + _GOOD_JOINT + "</robot>\n"

BAD = {
    # case: (file text, base_link, sensor_link, words the one-line message must contain)
    "not-xml": ("this is not <xml at all", None, "b", ["not well-formed XML", "line 1"]),
    "truncated": (_robot(_GOOD_JOINT)[:-12], None, "b", ["not well-formed XML"]),
    "not-a-robot": ('<?xml version="1.0"?><sdf version="1.6"><model name="m"/></sdf>', None, "b", ["<sdf>", "not <robot>"]),
    "missing-sensor-link": (_robot(_GOOD_JOINT), None, "tool0", ["sensor_link 'tool0'", "not a link"]),
    "unknown-base-link": (_robot(_GOOD_JOINT), "base", "b", ["base_link 'base'"]),
    "sensor-not-below-base": (_robot(_GOOD_JOINT), "b", "a", ["sensor_link 'a'", "not below base_link 'b'"]),
    "no-joint-on-chain": (_robot(_GOOD_JOINT), "a", "a", ["no revolute", "'a'"]),
    "mimic": (_robot(_GOOD_JOINT.replace("</joint>", '<mimic joint="j0" multiplier="1"/></joint>')), None, "b", ["joint 'j1'", "mimic"]),
    "floating": (_robot(_GOOD_JOINT.replace('type="revolute"', 'type="floating"')), None, "b", ["joint 'j1'", "'floating'"]),
    "planar": (_robot(_GOOD_JOINT.replace('type="revolute"', 'type="planar"')), None, "b", ["joint 'j1'", "'planar'"]),
    "unknown-type": (_robot(_GOOD_JOINT.replace('type="revolute"', 'type="ball"')), None, "b", ["joint 'j1'", "'ball'", "unknown"]),
    "nan-origin": (_robot(_GOOD_JOINT.replace('xyz="0 0 0.1"', 'xyz="0 nan 0.1"')), None, "b", ["joint 'j1'", "<origin xyz>", "not finite"]),
    "inf-rpy": (_robot(_GOOD_JOINT.replace('rpy="0 0 0"', 'rpy="0 inf 0"')), None, "b", ["joint 'j1'", "<origin rpy>", "not finite"]),
    "two-numbers": (_robot(_GOOD_JOINT.replace('xyz="0 0 0.1"', 'xyz="0 0.1"')), None, "b", ["joint 'j1'", "<origin xyz>", "not 3 numbers"]),
    "garbage-number": (_robot(_GOOD_JOINT.replace('xyz="0 0 0.1"', 'xyz="0 0 ${d1}"')), None, "b", ["joint 'j1'", "<origin xyz>", "${d1}"]),
    "zero-axis": (_robot(_GOOD_JOINT.replace('<axis xyz="0 0 1"/>', '<axis xyz="0 0 0"/>')), None, "b", ["joint 'j1'", "<axis xyz>", "zero"]),
    "nan-limit": (_robot(_GOOD_JOINT.replace('lower="-1"', 'lower="NaN"')), None, "b", ["joint 'j1'", "<limit lower>"]),
    "missing-limit": (_robot(_GOOD_JOINT.replace('<limit lower="-1" upper="1"/>', "")), None, "b", ["joint 'j1'", "no <limit>"]),
    "inverted-limit": (_robot(_GOOD_JOINT.replace('lower="-1" upper="1"', 'lower="1" upper="-1"')), None, "b", ["joint 'j1'", "lower 1.0 is above upper -1.0"]),
    "entity-bomb": (_BOMB, None, "b", ["refused", "DOCTYPE"]),
    "two-roots": (_robot(_GOOD_JOINT) .replace('<link name="b"/>', '<link name="b"/><link name="c"/>'), None, "b", ["2 root links", "'a'", "'c'", "base_link"]),
    "missing-parent": (_robot(_GOOD_JOINT.replace('<parent link="a"/>', "")), None, "b", ["joint 'j1'", "no <parent>"]),
    "missing-child-attr": (_robot(_GOOD_JOINT.replace('<child link="b"/>', "<child/>")), None, "b", ["joint 'j1'", "<child>", "'link'"]),
    "undeclared-link": (_robot(_GOOD_JOINT.replace('<child link="b"/>', '<child link="zz"/>')), None, "b", ["joint 'j1'", "'zz'"]),
    "duplicate-link": (_robot(_GOOD_JOINT).replace('<link name="b"/>', '<link name="b"/><link name="b"/>'), None, "b", ["link 'b'", "twice"]),
    "duplicate-joint": (_robot(_GOOD_JOINT + _GOOD_JOINT.replace('<parent link="a"/><child link="b"/>', '<parent link="b"/><child link="c"/>')).replace('<link name="b"/>', '<link name="b"/><link name="c"/>'),
                        None, "c", ["joint 'j1'", "twice"]),
    "two-parents": (_robot(_GOOD_JOINT + _GOOD_JOINT.replace('name="j1"', 'name="j2"')), None, "b", ["joint 'j2'", "already the child of joint 'j1'"]),
    "cycle": (_robot(_GOOD_JOINT + _GOOD_JOINT.replace('name="j1"', 'name="j2"').replace('<parent link="a"/><child link="b"/>', '<parent link="b"/><child link="a"/>')),
              "a", "b", ["cycle"]),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_urdf_raises_one_line_input_error(tmp_path, case):
    text, base, sensor, words = BAD[case]
    path = tmp_path / f"{case}.urdf"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(InputError) as caught:
        chain_from_urdf(path, base, sensor, name_for_errors=f"robots/{case}.urdf")
    message = str(caught.value)
    assert "\n" not in message
    assert message.startswith(f"robots/{case}.urdf: ")
    for word in words:
        assert word in message, (message, word)


def test_bad_joint_off_the_chain_is_ignored(tmp_path):
    body = _GOOD_JOINT + """<link name="c"/><link name="d"/>
      <joint name="finger" type="prismatic"><parent link="b"/><child link="c"/><axis xyz="0 0 0"/><mimic joint="j1"/></joint>
      <joint name="free" type="floating"><parent link="a"/><child link="d"/><origin xyz="nan 0 0"/></joint>"""
    path = tmp_path / "arm.urdf"
    path.write_text(_robot(body), encoding="utf-8")
    chain = chain_from_urdf(path, None, "b", name_for_errors="arm.urdf")
    assert [j.name for j in chain.joints] == ["j1"]


def test_missing_file_and_oversized_file(tmp_path, monkeypatch):
    with pytest.raises(InputError, match=r"^nowhere\.urdf: no such file"):
        chain_from_urdf(tmp_path / "nowhere.urdf", None, "b", name_for_errors="nowhere.urdf")
    path = tmp_path / "big.urdf"
    path.write_text(_robot(_GOOD_JOINT), encoding="utf-8")
    assert urdf_module.MAX_URDF_BYTES == 50 * 1024 * 1024
    monkeypatch.setattr(urdf_module, "MAX_URDF_BYTES", 100)
    with pytest.raises(InputError, match=r"^big\.urdf: \d+ bytes is over wrenchcal's input limit of 100 bytes"):
        chain_from_urdf(path, None, "b", name_for_errors="big.urdf")


def test_internal_entity_without_expansion_is_refused(tmp_path):
    text = '<?xml version="1.0"?><!DOCTYPE robot [<!ENTITY d "0.1">]><robot name="r"><link name="a"/></robot>'
    path = tmp_path / "e.urdf"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(InputError, match="DOCTYPE"):
        chain_from_urdf(path, None, "a", name_for_errors="e.urdf")
