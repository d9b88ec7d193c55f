"""Conformance: every robot is held to the same gravity physics.

One suite, parametrised over every kind of robot wrenchcal models: the MedRUE,
the built-in ``ur5e`` (DH) and ``panda`` (modified DH), two arms read from real
URDFs of the ``example-robot-data`` package (the UR5 to ``tool0``, the 7-joint
Panda from ``panda_link0`` to ``panda_link8``, with a rotated sensor), and a DH
arm given by a robot file with a rotated, offset sensor and a wall mounting
(gravity along the base's +x). Each case uses valid configurations from the
robot's own pools and randomly perturbed parameters (±2 mm, ±1°, mass ±2 %).

Generic checks (every robot):

* Jacobians (position and wrench) equal central finite differences (step 1e-6 SI;
  per column ``|J − FD| ≤ 1e-6·max|J_k| + 1e-9·max|J|``);
* batch equals loop: row-by-row forward equals the batched forward to 1e-14
  (relative to the largest value), and so do the Jacobians;
* ``|F| = m g``; ``τ = (p_G − p_S) × F`` with the lever arm in the sensor frame;
  the force rotated back into the world frame is ``(0, 0, −m g)``, and for a serial
  arm at its nominal mounting, in the base frame it is ``m g`` times the robot
  file's gravity direction.

Invariances (serial arms; the MedRUE's own are in ``tests/test_model.py``), exact to
1e-12 of the weight ``m g``: every kinematic length parameter leaves the wrench
unchanged; ``p_S`` and ``p_G`` enter only as ``p_G − p_S``; with gravity along the
base's −z and joint 1 vertical, the mounting heading ``alpha0``, joint 1's offset
and joint 1 itself do not change the wrench; the UR's parallel joints 2–4 show
only the sum of their offsets; a rotation of the sensor (with its tool) about the
last joint's axis is the same as that joint's offset.

Identifiability: the rank of the augmented model (kinematic + core parameters + 6
bias columns) over a pool is 24 of 45 for the UR5e and 26 of 47 for the Panda, and
the same arm read from a URDF (55 and 61 columns) has the same rank.
"""

from __future__ import annotations

import importlib.metadata
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from wrenchcal.calibrate import BIAS_NAMES, augmented_predictor
from wrenchcal.jacobian import robot_identifiability
from wrenchcal.robots import GravityRobot, get_robot
from wrenchcal.robots.core import GRAVITY

MM, DEG = 1e-3, math.pi / 180.0
POOL = 200  # configurations drawn from each robot's own pools
FD_ROWS = 12  # configurations for the finite-difference check
BATCH_ROWS = 20  # configurations evaluated one by one against the batch
FD_STEP = 1e-6
EXACT = 1e-12  # invariances, relative to the weight m g


def robots_dir() -> Path:
    """example-robot-data's ``robots`` folder (the package has no Python module since 6.0)."""
    dist = importlib.metadata.distribution("example-robot-data")
    return Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data/robots")))


def _urdf_file(urdf: Path, base_link: str | None, sensor_link: str, sensor: str, tool: str) -> str:
    base = f'base_link = "{base_link}"\n' if base_link else ""
    return f'[robot]\nurdf = "{urdf.as_posix()}"\n{base}sensor_link = "{sensor_link}"\n{sensor}\n{tool}\n'


#: A DH arm (UR10e's published table) mounted on a wall, sensor rotated and offset.
#: ``min_height_mm`` is lowered because the joint-box sampler measures height along
#: −gravity, which a wall-mounted arm's joint 2 never clears (see
#: ``test_wall_mounted_arm_samples_with_the_default_workspace``).
WALL_DH = """
[robot]
name = "ur10e_wall"
convention = "dh"
dh = [[ 90.0,     0.0,  0.0, 180.7],
      [  0.0,  -612.7,  0.0,   0.0],
      [  0.0, -571.55,  0.0,   0.0],
      [ 90.0,     0.0,  0.0, 174.15],
      [-90.0,     0.0,  0.0, 119.85],
      [  0.0,     0.0,  0.0, 116.55]]
joint_limits_deg = [[-360, 360], [-360, 360], [-180, 180], [-360, 360], [-360, 360], [-360, 360]]
[sensor]
xyz_mm = [5.0, -3.0, 20.0]
rpy_deg = [10.0, -20.0, 35.0]
[mounting]
gravity = [1, 0, 0]
[tool]
mass_kg = 1.5
cog_mm = [10.0, -5.0, 60.0]
tcp_mm = [0.0, 0.0, 120.0]
"""


@dataclass
class Case:
    """A robot with its test data and the structure its invariances need."""

    name: str
    robot: GravityRobot
    q: np.ndarray  # (N, n) valid configurations from the robot's pools
    p: np.ndarray  # perturbed parameters
    serial: bool = True
    #: the robot file's gravity direction and sensor-frame centre of gravity (m), if from a file
    gravity: np.ndarray | None = None
    cog_sensor: np.ndarray | None = None
    #: parameters to zero so that gravity is along base −z and joint 1 is vertical (None: no such setting)
    vertical: tuple[str, ...] | None = None
    #: parallel consecutive joints (0-based j, j+1) and the parameters that tilt one against the other
    parallel: list[tuple[int, tuple[str, ...]]] = field(default_factory=list)

    @property
    def names(self) -> tuple[str, ...]:
        return self.robot.params.names

    def with_values(self, p: np.ndarray, values: dict[str, float]) -> np.ndarray:
        out = p.copy()
        for name, value in values.items():
            out[self.names.index(name)] = value
        return out

    @property
    def weight(self) -> float:
        return float(self.p[self.names.index("m")]) * GRAVITY


def _perturbed(robot: GravityRobot, rng: np.random.Generator) -> np.ndarray:
    p = np.array(robot.params.nominal)
    for k, kind in enumerate(robot.params.kinds):
        scale = {"length": 2 * MM, "angle": 1 * DEG, "mass": 0.02 * p[k]}[kind]
        p[k] += rng.uniform(-scale, scale)
    return p


def _build(name: str, tmp: Path) -> Case:
    rng = np.random.default_rng([ord(c) for c in name])
    extra: dict = {}
    if name in ("medrue", "ur5e", "panda"):
        robot = get_robot(name)
        if name == "ur5e":
            extra = dict(gravity=np.array([0.0, 0.0, -1.0]), cog_sensor=np.array([0.0, 0.0, 50.0]) * MM, vertical=("beta0", "gamma0"),
                         parallel=[(1, ("dalpha2", "beta2")), (2, ("dalpha3", "beta3"))])
        elif name == "panda":
            extra = dict(gravity=np.array([0.0, 0.0, -1.0]), cog_sensor=np.array([0.0, 0.0, 50.0]) * MM, vertical=("beta0", "gamma0", "dalpha1"))
    elif name == "urdf-ur5":
        path = tmp / "ur5.toml"
        path.write_text(_urdf_file(robots_dir() / "ur_description/urdf/ur5_robot.urdf", None, "tool0", "", '[tool]\nmass_kg = 0.8\ncog_mm = [3.0, -2.0, 40.0]'))
        robot = get_robot(str(path))
        # shoulder_lift, elbow and wrist_1 turn about parallel y axes (elbow's origin has no rotation, wrist_1's is about y)
        extra = dict(gravity=np.array([0.0, 0.0, -1.0]), cog_sensor=np.array([3.0, -2.0, 40.0]) * MM,
                     vertical=("beta0", "gamma0", "shoulder_pan_joint_rx", "shoulder_pan_joint_ry"),
                     parallel=[(1, ("elbow_joint_rx", "elbow_joint_rz")), (2, ("wrist_1_joint_rx", "wrist_1_joint_rz"))])
    elif name == "urdf-panda":
        path = tmp / "panda_urdf.toml"
        sensor = "[sensor]\nxyz_mm = [0.0, 0.0, 5.0]\nrpy_deg = [0.0, 0.0, -45.0]"
        path.write_text(_urdf_file(robots_dir() / "panda_description/urdf/panda.urdf", "panda_link0", "panda_link8", sensor, '[tool]\nmass_kg = 1.2\ncog_mm = [4.0, 6.0, 70.0]'))
        robot = get_robot(str(path))
        extra = dict(gravity=np.array([0.0, 0.0, -1.0]), cog_sensor=np.array([4.0, 6.0, 70.0]) * MM,
                     vertical=("beta0", "gamma0", "panda_joint1_rx", "panda_joint1_ry"))
    elif name == "dh-wall":
        path = tmp / "wall.toml"
        path.write_text(WALL_DH)
        robot = get_robot(str(path))
        extra = dict(gravity=np.array([1.0, 0.0, 0.0]), cog_sensor=np.array([10.0, -5.0, 60.0]) * MM, vertical=None,
                     parallel=[(1, ("dalpha2", "beta2")), (2, ("dalpha3", "beta3"))])
    else:  # pragma: no cover
        raise KeyError(name)
    assert isinstance(robot, GravityRobot)
    whole, _ = robot.workspace.pools(robot, POOL, rng)  # type: ignore[attr-defined]
    q = whole.q
    p = _perturbed(robot, rng)
    ok = robot.forward(q, p).assembled
    assert ok.mean() > 0.9, f"{name}: perturbed parameters disassemble {np.count_nonzero(~ok)} of {len(q)} configurations"
    case = Case(name, robot, q[ok], p, serial=name != "medrue", **extra)
    assert np.all(robot.forward(case.q).valid)
    return case


ROBOTS = ("medrue", "ur5e", "panda", "urdf-ur5", "urdf-panda", "dh-wall")
SERIAL = ROBOTS[1:]


@pytest.fixture(scope="module")
def cases() -> dict[str, Case]:
    return {}


@pytest.fixture(scope="module")
def case_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("robots")


def get_case(cases: dict[str, Case], case_dir: Path, name: str) -> Case:
    if name not in cases:
        cases[name] = _build(name, case_dir)
    return cases[name]


@pytest.fixture(params=ROBOTS)
def case(request, cases, case_dir) -> Case:
    return get_case(cases, case_dir, request.param)


@pytest.fixture(params=SERIAL)
def arm(request, cases, case_dir) -> Case:
    return get_case(cases, case_dir, request.param)


def scipy_euler(alpha: float, beta: float, gamma: float) -> np.ndarray:
    """``R(α, β, γ) = Rx(γ) Ry(β) Rz(α)`` by scipy (intrinsic X-Y-Z), independent of wrenchcal."""
    return Rotation.from_euler("XYZ", [gamma, beta, alpha]).as_matrix()


def sensor_frame(case: Case, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``R_S``, ``p_S``, ``p_G`` (flange frame) at ``p``."""
    v = dict(zip(case.names, p))
    return scipy_euler(v["alphaS"], v["betaS"], v["gammaS"]), np.array([v["xS"], v["yS"], v["zS"]]), np.array([v["xG"], v["yG"], v["zG"]])


# -- generic checks, every robot --------------------------------------------------------


def test_jacobians_equal_central_differences(case: Case):
    robot, q, p = case.robot, case.q[:FD_ROWS], case.p
    jac = robot.jacobians(q, p)
    n_params = len(p)
    fd_pos = np.empty((len(q), 3, n_params))
    fd_wr = np.empty((len(q), 6, n_params))
    for k in range(n_params):
        step = np.zeros(n_params)
        step[k] = FD_STEP
        plus, minus = robot.forward(q, p + step), robot.forward(q, p - step)
        assert np.all(plus.assembled) and np.all(minus.assembled)
        fd_pos[:, :, k] = (plus.position - minus.position) / (2 * FD_STEP)
        fd_wr[:, :, k] = (plus.wrench - minus.wrench) / (2 * FD_STEP)
    for label, exact, fd in (("position", jac.d_position, fd_pos), ("wrench", jac.d_wrench, fd_wr)):
        column_scale = np.max(np.abs(exact), axis=(0, 1))
        tol = 1e-6 * column_scale + 1e-9 * np.max(np.abs(exact))
        err = np.max(np.abs(exact - fd), axis=(0, 1))
        worst = int(np.argmax(err / tol))
        assert np.all(err <= tol), f"{case.name}: d_{label}/d{case.names[worst]}: error {err[worst]:.3g} > {tol[worst]:.3g}"


def test_batch_equals_loop(case: Case):
    robot, q, p = case.robot, case.q, case.p
    batch = robot.forward(q, p)
    rows = [robot.forward(q[i : i + 1], p) for i in range(BATCH_ROWS)]
    for field_name in ("position", "wrench", "rotation"):
        whole = getattr(batch, field_name)
        one_by_one = np.concatenate([getattr(row, field_name) for row in rows])
        np.testing.assert_allclose(one_by_one, whole[:BATCH_ROWS], rtol=0, atol=1e-14 * np.max(np.abs(whole)), err_msg=f"{case.name}: {field_name}")
    np.testing.assert_array_equal(np.concatenate([row.valid for row in rows]), batch.valid[:BATCH_ROWS])
    jac = robot.jacobians(q[:10], p)
    for i in range(10):
        one = robot.jacobians(q[i : i + 1], p)
        for name in ("d_position", "d_wrench"):
            whole = getattr(jac, name)
            np.testing.assert_allclose(getattr(one, name)[0], whole[i], rtol=0, atol=1e-14 * np.max(np.abs(whole)), err_msg=f"{case.name}: {name}")


def test_force_is_the_weight(case: Case):
    force = case.robot.forward(case.q, case.p).wrench[:, :3]
    np.testing.assert_allclose(np.linalg.norm(force, axis=1), case.weight, rtol=1e-13)


def test_torque_is_lever_arm_cross_force(case: Case):
    wrench = case.robot.forward(case.q, case.p).wrench
    rs, ps, pg = sensor_frame(case, case.p)
    arm = rs.T @ (pg - ps)  # the lever arm in the sensor frame
    np.testing.assert_allclose(wrench[:, 3:], np.cross(arm, wrench[:, :3]), rtol=0, atol=EXACT * case.weight)


def test_nominal_cog_is_the_files_sensor_frame_cog(arm: Case):
    """At nominal, the lever arm in the sensor frame is the robot file's ``[tool] cog_mm``."""
    assert arm.cog_sensor is not None
    nominal = np.array(arm.robot.params.nominal)
    rs, ps, pg = sensor_frame(arm, nominal)
    np.testing.assert_allclose(rs.T @ (pg - ps), arm.cog_sensor, rtol=0, atol=1e-15)
    wrench = arm.robot.forward(arm.q, nominal).wrench
    np.testing.assert_allclose(wrench[:, 3:], np.cross(arm.cog_sensor, wrench[:, :3]), rtol=0, atol=EXACT * arm.weight)


def test_gravity_rotated_back_is_vertical_in_the_world(case: Case):
    result = case.robot.forward(case.q, case.p)
    v = dict(zip(case.names, case.p))
    if case.serial:  # rotation: the sensor frame in the base frame; the mounting turns the base into the world
        sensor_in_world = np.einsum("ij,njk->nik", scipy_euler(v["alpha0"], v["beta0"], v["gamma0"]), result.rotation)
    else:  # rotation: the tool frame in the world frame; the tool frame sits in the sensor frame
        sensor_in_world = result.rotation @ scipy_euler(v["alphaT"], v["betaT"], v["gammaT"]).T
    force_world = np.einsum("nij,nj->ni", sensor_in_world, result.wrench[:, :3])
    expected = np.broadcast_to([0.0, 0.0, -case.weight], force_world.shape)
    np.testing.assert_allclose(force_world, expected, rtol=0, atol=EXACT * case.weight)


def test_gravity_in_the_base_frame_is_the_files_direction(arm: Case):
    nominal = np.array(arm.robot.params.nominal)
    result = arm.robot.forward(arm.q, nominal)
    force_base = np.einsum("nij,nj->ni", result.rotation, result.wrench[:, :3])
    assert arm.gravity is not None
    weight = nominal[arm.names.index("m")] * GRAVITY
    expected = np.broadcast_to(weight * arm.gravity / np.linalg.norm(arm.gravity), force_base.shape)
    np.testing.assert_allclose(force_base, expected, rtol=0, atol=EXACT * weight)


# -- invariances, serial arms -------------------------------------------------------------


def assert_same_wrench(case: Case, q1: np.ndarray, p1: np.ndarray, q2: np.ndarray, p2: np.ndarray, what: str) -> None:
    w1, w2 = case.robot.forward(q1, p1).wrench, case.robot.forward(q2, p2).wrench
    np.testing.assert_allclose(w2, w1, rtol=0, atol=EXACT * case.weight, err_msg=f"{case.name}: {what}")


def assert_other_wrench(case: Case, q1: np.ndarray, p1: np.ndarray, q2: np.ndarray, p2: np.ndarray, what: str) -> None:
    """The control: without the invariance's condition the wrench does change."""
    w1, w2 = case.robot.forward(q1, p1).wrench, case.robot.forward(q2, p2).wrench
    assert np.max(np.abs(w2 - w1)) > 1e-6 * case.weight, f"{case.name}: {what} changes nothing (the check has no teeth)"


def test_kinematic_lengths_leave_the_wrench_unchanged(arm: Case):
    rng = np.random.default_rng(1)
    lengths = [k for k in range(arm.robot.n_kinematic) if arm.robot.params.kinds[k] == "length"]
    assert lengths
    p2 = arm.p.copy()
    p2[lengths] += rng.uniform(-5 * MM, 5 * MM, size=len(lengths))
    assert_same_wrench(arm, arm.q, arm.p, arm.q, p2, "kinematic lengths")
    moved = np.linalg.norm(arm.robot.forward(arm.q, p2).position - arm.robot.forward(arm.q, arm.p).position, axis=1)
    assert np.all(moved > 1e-4)  # they do move the tool


def test_sensor_and_cog_positions_enter_only_as_their_difference(arm: Case):
    rng = np.random.default_rng(2)
    shift = rng.uniform(-0.05, 0.05, size=3)
    names = ("xS", "yS", "zS", "xG", "yG", "zG")
    values = {n: arm.p[arm.names.index(n)] + shift[k % 3] for k, n in enumerate(names)}
    assert_same_wrench(arm, arm.q, arm.p, arm.q, arm.with_values(arm.p, values), "common shift of p_S and p_G")
    # either alone moves only the torque
    for name in names:
        p2 = arm.with_values(arm.p, {name: arm.p[arm.names.index(name)] + 0.01})
        w1, w2 = arm.robot.forward(arm.q, arm.p).wrench, arm.robot.forward(arm.q, p2).wrench
        np.testing.assert_allclose(w2[:, :3], w1[:, :3], rtol=0, atol=EXACT * arm.weight)
        assert np.max(np.abs(w2[:, 3:] - w1[:, 3:])) > 1e-4 * arm.weight


def test_rotation_about_the_vertical_leaves_the_wrench_unchanged(arm: Case):
    if arm.vertical is None:
        pytest.skip(f"{arm.name}: gravity is not along the base z axis, so no parameter turns the arm about the vertical")
    p = arm.with_values(arm.p, {name: 0.0 for name in arm.vertical})
    gravity_base = arm.robot.core.frames(p).gravity_base
    np.testing.assert_allclose(gravity_base[:2], 0.0, atol=1e-15)
    eps = 0.3
    a0 = arm.names.index("alpha0")
    assert_same_wrench(arm, arm.q, p, arm.q, arm.with_values(p, {"alpha0": p[a0] + eps}), "mounting heading alpha0")
    q2 = arm.q.copy()
    q2[:, 0] += eps
    assert_same_wrench(arm, arm.q, p, q2, p, "joint 1 (vertical)")
    if "dtheta1" in arm.names:
        assert_same_wrench(arm, arm.q, p, arm.q, arm.with_values(p, {"dtheta1": p[arm.names.index("dtheta1")] + eps}), "joint 1 offset dtheta1")
    assert_other_wrench(arm, arm.q, arm.p, q2, arm.p, "joint 1 with a tilted base")


def test_parallel_joint_offsets_show_only_as_their_sum(arm: Case):
    if not arm.parallel:
        pytest.skip(f"{arm.name}: no parallel consecutive joints")
    eps = 0.2
    for j, tilts in arm.parallel:
        p = arm.with_values(arm.p, {name: 0.0 for name in tilts})
        q2 = arm.q.copy()
        q2[:, j] += eps
        q2[:, j + 1] -= eps
        assert_same_wrench(arm, arm.q, p, q2, p, f"joints {j + 1} and {j + 2}: +ε and −ε")
        if f"dtheta{j + 1}" in arm.names:  # DH: the same with the offsets themselves
            a, b = f"dtheta{j + 1}", f"dtheta{j + 2}"
            p2 = arm.with_values(p, {a: p[arm.names.index(a)] + eps, b: p[arm.names.index(b)] - eps})
            assert_same_wrench(arm, arm.q, p, arm.q, p2, f"{a} + ε, {b} − ε")
        assert_other_wrench(arm, arm.q, arm.p, q2, arm.p, f"joints {j + 1} and {j + 2} with their axes tilted")


def test_sensor_rotation_about_the_last_axis_is_the_last_joint_offset(arm: Case):
    robot, q, p = arm.robot, arm.q, arm.p
    eps = 0.3
    q2 = q.copy()
    q2[:, -1] += eps
    # the last joint's axis in the flange frame, from two flange poses (exact: R_f' = R_f Rot(axis, ε))
    r1 = robot.flange(q, p[: robot.n_kinematic]).rotation
    r2 = robot.flange(q2, p[: robot.n_kinematic]).rotation
    rotvec = Rotation.from_matrix(np.einsum("nji,njk->nik", r1, r2)).as_rotvec()
    np.testing.assert_allclose(rotvec, np.broadcast_to(rotvec[0], rotvec.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(rotvec[0]), eps, rtol=1e-12)
    turn = Rotation.from_rotvec(rotvec[0]).as_matrix()
    # turn the sensor, with the tool on it, about that axis: R_S' = Rot R_S, p_S' = Rot p_S, p_G' = Rot p_G
    rs, ps, pg = sensor_frame(arm, p)
    gamma, beta, alpha = Rotation.from_matrix(turn @ rs).as_euler("XYZ")
    ps2, pg2 = turn @ ps, turn @ pg
    values = {"alphaS": alpha, "betaS": beta, "gammaS": gamma}
    values.update({n: v for n, v in zip(("xS", "yS", "zS", "xG", "yG", "zG"), np.concatenate([ps2, pg2]))})
    assert_same_wrench(arm, q2, p, q, arm.with_values(p, values), "sensor turned about the last joint axis vs last joint offset")
    assert_other_wrench(arm, q, p, q2, p, "the last joint's offset")


# -- identifiability ----------------------------------------------------------------------


@pytest.mark.parametrize(("name", "rank", "columns"), [("ur5e", 24, 45), ("panda", 26, 47)])
def test_identifiability_rank_of_the_augmented_model(name: str, rank: int, columns: int):
    robot = get_robot(name)
    whole, _ = robot.workspace.pools(robot, POOL, np.random.default_rng(0))  # type: ignore[attr-defined]
    jac = augmented_predictor(robot, whole.q)(np.concatenate([robot.params.nominal, np.zeros(6)])).jacobian
    names = robot.params.names + BIAS_NAMES
    assert jac.shape[1] == len(names) == columns
    ident = robot_identifiability(robot, jac, names)
    assert ident.rank == rank
    kept = set(ident.identifiable_names)
    kinds = dict(zip(robot.params.names, robot.params.kinds))
    # gravity sees orientation only: no length but the lever arm, no heading about gravity, no joint-1 offset
    assert {n for n, k in kinds.items() if k == "length" and n in kept} <= {"xG", "yG", "zG"}
    assert not {"alpha0", "dtheta1"} & kept
    assert set(BIAS_NAMES) <= kept and "m" in kept
    if name == "ur5e":
        assert len({"dtheta2", "dtheta3", "dtheta4"} & kept) == 1  # only their sum
        assert len({"dtheta6", "alphaS"} & kept) == 1  # sensor rotation about the last axis ≡ its offset


#: The same arm described another way sees the same: a URDF's 6 error motions per joint
#: span what the minimal DH model spans, and a wall mounting trades the heading about
#: gravity (now joint 1's offset is visible) for the tilt about it (alpha0 ≡ dtheta1).
SAME_RANK = {"ur5e": 24, "urdf-ur5": 24, "dh-wall": 24, "panda": 26, "urdf-panda": 26}


def test_identifiability_rank_does_not_depend_on_the_description(arm: Case):
    robot = arm.robot
    jac = augmented_predictor(robot, arm.q)(np.concatenate([robot.params.nominal, np.zeros(6)])).jacobian
    ident = robot_identifiability(robot, jac, robot.params.names + BIAS_NAMES)
    assert ident.rank == SAME_RANK[arm.name]
    lengths = {n for n, k in zip(robot.params.names, robot.params.kinds) if k == "length"} - {"xG", "yG", "zG"}
    assert not lengths & set(ident.identifiable_names)


def test_wall_mounted_arm_samples_with_the_default_workspace(tmp_path: Path):
    path = tmp_path / "wall.toml"
    path.write_text(WALL_DH)
    robot = get_robot(str(path))
    whole, _ = robot.workspace.pools(robot, 50, np.random.default_rng(0))  # type: ignore[attr-defined]
    assert len(whole.q) == 50  # heights are measured from the mounting plane (base z), not along gravity
    assert np.all(whole.position[:, 2] >= 0.05) and np.all(robot.joint_origins(whole.q)[:, 1:, 2] >= 0.05 - 1e-12)
