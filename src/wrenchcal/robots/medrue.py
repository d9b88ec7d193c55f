"""The MedRUE hybrid serial-parallel ultrasound robot (paper §2, Eqs. 1–22).

Structure (paper §2.1, DESIGN.md "MedRUE model"):

* a linear guide ``q1`` moves two parallel five-bar mechanisms along ``x0``;
  plane ``i`` lies at ``x = q1 + δq1 + (−1)^i d4i``;
* five-bar ``i`` has anchors ``A_i``, ``C_i`` (y, z in F_base), proximal links
  ``L_i1`` (at ``A_i``, joint ``q2``/``q4``) and ``L_i3`` (at ``C_i``, joint
  ``q3``/``q5``) and distal links ``L_i2`` (``B_iE_i``), ``L_i4`` (``D_iE_i``);
* the local frame F_i has its origin midway between the anchors, ``A_i`` at
  ``(+a_i, 0)`` and ``C_i`` at ``(−a_i, 0)`` (Eqs. 4–5); ``E_i`` follows from
  Eqs. 6–8 on the branch ``Rz(+π/2) r̂_DB``; Eq. 10 maps it to F_base with
  ``θ_i = atan2(C_iy − A_iy, C_iz − A_iz)`` (Eq. 11 corrected, DESIGN.md #2);
* the universal-joint centres are ``G_1 = E_1 + d31 x̂0`` and
  ``G_2 = E_2 − d32 x̂0`` (DESIGN.md #5); the wrist x axis is
  ``u = (G_2 − G_1)/‖G_2 − G_1‖`` (Eq. 12), ``γ = q_DE1 + q6 + δq6`` with
  ``q_DE1 = atan2(e_z, e_y)`` of ``D_1→E_1`` in F_base, ``α`` from Eq. 13 and
  ``β = atan2(Ψ, u_x)`` (Eq. 14, DESIGN.md #6); ``T_wrist = G_1 + R_wrist
  [d41 + d5, 0, 0]ᵀ`` (Eq. 15);
* tool centre in the world frame: ``A_base^world A_wrist^0 A_sensor^wrist
  A_tool^sensor`` (Eq. 1);
* gravity wrench in F_sensor (Eqs. 17–22, DESIGN.md #7):
  ``f_w = (R_base^world R_wrist^base)ᵀ [0, 0, −m g]ᵀ``, ``f_s = R_Sᵀ f_w``,
  ``τ_s = R_Sᵀ ((p_G − p_S) × f_w)``.

The Jacobians are exact: the five-bars and the wrist run on forward-mode duals
(:mod:`wrenchcal.autodiff`), the constant frames are differentiated in closed form.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources

import numpy as np
from numpy.typing import NDArray

from wrenchcal import autodiff as ad
from wrenchcal.autodiff import Dual
from wrenchcal.params import Kind, Parameter, ParameterSpec
from wrenchcal.priors import MEDRUE_TOLERANCES
from wrenchcal.robots.base import Array, FlangeResult, GravityRobot, JointSpec, speeds_from_table
from wrenchcal.robots.core import GRAVITY as GRAVITY, WORLD_LAYOUT, GravityCore, core_parameters, rotation_vee
from wrenchcal.rotations import euler_xyz_angles


_MM = 1e-3
_DEG = math.pi / 180.0


def _medrue_parameters() -> list[Parameter]:
    """The 49 parameters of paper §3 with Table 1's nominal values (DESIGN.md #1)."""
    table: list[tuple[str, str, Kind, float]] = []
    for i in (1, 2):
        group = f"five-bar {i}"
        table += [
            (f"A{i}y", group, "length", -233.0),
            (f"A{i}z", group, "length", 178.0),
            (f"C{i}y", group, "length", -83.0),
            (f"C{i}z", group, "length", 438.0),
            (f"L{i}1", group, "length", 400.0),
            (f"L{i}2", group, "length", 520.0),
            (f"L{i}3", group, "length", 400.0),
            (f"L{i}4", group, "length", 520.0),
        ]
    table.append(("dq1", "joint offsets", "length", 0.0))
    table += [(f"dq{j}", "joint offsets", "angle", 0.0) for j in range(2, 7)]
    table += [
        ("d31", "tool part", "length", 0.0),
        ("d32", "tool part", "length", 0.0),
        ("d41", "tool part", "length", 41.5),
        ("d42", "tool part", "length", 41.5),
        ("d5", "tool part", "length", 0.0),
    ]
    to_si = {"length": _MM, "angle": _DEG, "mass": 1.0}
    kinematic = [Parameter(name, group, kind, value * to_si[kind]) for name, group, kind, value in table]
    core_nominal = {
        "x0": 109.0, "y0": 139.0, "z0": -31.0,
        "zT": 134.6, "alphaT": 67.512,
        "xS": 41.5, "zS": 41.7, "alphaS": -67.512,
        "zG": 152.4,
    }
    kinds = {name: kind for name, _, kind in WORLD_LAYOUT.table()}
    nominal = {name: value * to_si[kinds[name]] for name, value in core_nominal.items()} | {"m": 0.365}
    return kinematic + core_parameters(WORLD_LAYOUT, nominal)


MEDRUE_PARAMETERS = ParameterSpec(_medrue_parameters())
MEDRUE_JOINTS = JointSpec(
    names=("q1", "q2", "q3", "q4", "q5", "q6"),
    kinds=("length", "angle", "angle", "angle", "angle", "angle"),
)

#: Number of kinematic parameters (five-bars, joint offsets, tool part); the core's follow.
_K = 27
_IDX = MEDRUE_PARAMETERS.index
#: Parameters of each five-bar, in the order the five-bar function takes them.
_FIVE_BAR_NAMES = {
    i: [f"A{i}y", f"A{i}z", f"C{i}y", f"C{i}z", f"L{i}1", f"L{i}2", f"L{i}3", f"L{i}4", f"dq{2 * i}", f"dq{2 * i + 1}"]
    for i in (1, 2)
}
_FIVE_BAR_COLS = {i: MEDRUE_PARAMETERS.indices(names) for i, names in _FIVE_BAR_NAMES.items()}
#: Parameters entering the wrist directly (besides the five-bar outputs).
_WRIST_NAMES = ["dq1", "dq6", "d31", "d32", "d41", "d42", "d5"]
_WRIST_COLS = MEDRUE_PARAMETERS.indices(_WRIST_NAMES)


@dataclass(frozen=True)
class MedRUELimits:
    """Workspace limits of the MedRUE (a wrenchcal decision: the paper gives none).

    Loaded from ``medrue.toml`` in this package; all values SI.

    Attributes
    ----------
    joint_min, joint_max : ndarray, shape (6,)
        Joint limits, m for ``q1``, rad for ``q2 … q6``.
    transmission_min, transmission_max : float
        Bounds on the angle at ``E_i`` between ``E_iB_i`` and ``E_iD_i``, rad.
    knee_min, knee_max : float
        Bounds on the angles at ``B_i`` (between ``B_iA_i`` and ``B_iE_i``) and at
        ``D_i`` (between ``D_iC_i`` and ``D_iE_i``), rad.
    tilt_max : float
        Largest angle between the bar ``G_1G_2`` and ``x0`` (universal-joint tilt), rad.
    """

    joint_min: Array
    joint_max: Array
    transmission_min: float
    transmission_max: float
    knee_min: float
    knee_max: float
    tilt_max: float


def load_medrue_config() -> dict:
    """The parsed ``medrue.toml`` (limits and workspace sampling), file units."""
    text = resources.files("wrenchcal.robots").joinpath("medrue.toml").read_text(encoding="utf-8")
    return tomllib.loads(text)


def _limits_from_config(config: dict) -> MedRUELimits:
    joints = config["joints"]
    lo, hi = [], []
    for column, kind in zip(MEDRUE_JOINTS.columns, MEDRUE_JOINTS.kinds):
        low, high = joints[column]
        factor = _MM if kind == "length" else _DEG
        lo.append(low * factor)
        hi.append(high * factor)
    mech = config["mechanism"]
    return MedRUELimits(
        joint_min=np.array(lo),
        joint_max=np.array(hi),
        transmission_min=mech["transmission_angle_deg"][0] * _DEG,
        transmission_max=mech["transmission_angle_deg"][1] * _DEG,
        knee_min=mech["knee_angle_deg"][0] * _DEG,
        knee_max=mech["knee_angle_deg"][1] * _DEG,
        tilt_max=mech["universal_joint_tilt_max_deg"] * _DEG,
    )


@dataclass(frozen=True)
class _FiveBar:
    """Outputs of one five-bar for N configurations (values or duals)."""

    e_y: ad.Scalar  # E_i in F_base, m
    e_z: ad.Scalar
    q_de: ad.Scalar  # angle of D_i→E_i about x0 from y0, rad
    closes: NDArray[np.bool_]
    transmission: Array  # angle at E_i, rad
    knee_b: Array  # angle at B_i, rad
    knee_d: Array  # angle at D_i, rad
    local_points: dict[str, tuple[Array, Array]]  # A, B, C, D, E in F_i (x, y), m
    plane: tuple[Array, Array, Array, Array]  # sin θ_i, cos θ_i, mid y, mid z (Eq. 10)


def _plane_to_base(x: ad.Scalar, y: ad.Scalar, sin_t: ad.Scalar, cos_t: ad.Scalar) -> tuple[ad.Scalar, ad.Scalar]:
    """Rotation part of Eq. 10: local (x, y) of F_i -> (y, z) of F_base."""
    return -sin_t * x + cos_t * y, -cos_t * x - sin_t * y


def _five_bar(geometry: Sequence[ad.Scalar], q_a: Array, q_b: Array) -> _FiveBar:
    """Eqs. 2–11 for one five-bar.

    Parameters
    ----------
    geometry : list of 10 scalars or duals
        ``A_y, A_z, C_y, C_z, L1, L2, L3, L4, δq_a, δq_b`` (m, rad).
    q_a, q_b : ndarray, shape (N,)
        Active joints at ``A`` and ``C``, rad.
    """
    a_y, a_z, c_y, c_z, l1, l2, l3, l4, dq_a, dq_b = geometry
    dy, dz = c_y - a_y, c_z - a_z
    span = ad.sqrt(dy * dy + dz * dz)  # |A C| = 2 a_i, Eq. 4
    half = span * 0.5
    sin_t, cos_t = dy / span, dz / span  # θ_i of the corrected Eq. 11
    angle_a, angle_b = q_a + dq_a, q_b + dq_b
    b_x = half + l1 * ad.cos(angle_a)  # Eq. 2, A at (+a, 0)
    b_y = l1 * ad.sin(angle_a)
    d_x = -half + l3 * ad.cos(angle_b)  # Eq. 3, C at (−a, 0)
    d_y = l3 * ad.sin(angle_b)
    v_x, v_y = b_x - d_x, b_y - d_y  # r_DB
    v2 = v_x * v_x + v_y * v_y
    ratio = ((l4 * l4 - l2 * l2) / v2 + 1.0) * 0.5  # Eq. 7
    s_x, s_y = v_x * ratio, v_y * ratio
    h2 = l4 * l4 - (s_x * s_x + s_y * s_y)
    closes = np.asarray(ad.value(h2) > 0.0) & np.asarray(ad.value(v2) > 0.0)
    height = ad.sqrt(h2) / ad.sqrt(v2)  # Eq. 8 with r̂_DB = r_DB/|r_DB|
    de_x = s_x - v_y * height  # Rz(π/2) (v_x, v_y) = (−v_y, v_x)
    de_y = s_y + v_x * height
    e_x, e_y = d_x + de_x, d_y + de_y  # Eq. 6, local frame
    mid_y, mid_z = (a_y + c_y) * 0.5, (a_z + c_z) * 0.5
    rot_y, rot_z = _plane_to_base(e_x, e_y, sin_t, cos_t)
    dir_y, dir_z = _plane_to_base(de_x, de_y, sin_t, cos_t)
    q_de = ad.atan2(dir_z, dir_y)
    v = {name: ad.value(x) for name, x in (("bx", b_x), ("by", b_y), ("dx", d_x), ("dy", d_y), ("ex", e_x), ("ey", e_y), ("half", half))}
    zero = 0.0 * v["half"]
    local = {
        "A": (v["half"], zero), "C": (-v["half"], zero),
        "B": (v["bx"], v["by"]), "D": (v["dx"], v["dy"]), "E": (v["ex"], v["ey"]),
    }
    plane = (ad.value(sin_t), ad.value(cos_t), ad.value(mid_y), ad.value(mid_z))
    return _FiveBar(rot_y + mid_y, rot_z + mid_z, q_de, closes, *_five_bar_angles(*v.values()), local, plane)


def _angle_between(ux: Array, uy: Array, vx: Array, vy: Array) -> Array:
    with np.errstate(invalid="ignore"):
        return np.abs(np.arctan2(ux * vy - uy * vx, ux * vx + uy * vy))


def _five_bar_angles(
    b_x: Array, b_y: Array, d_x: Array, d_y: Array, e_x: Array, e_y: Array, half: Array
) -> tuple[Array, Array, Array]:
    """Transmission angle at E and knee angles at B and D, rad (NaN where not closed)."""
    transmission = _angle_between(b_x - e_x, b_y - e_y, d_x - e_x, d_y - e_y)
    knee_b = _angle_between(half - b_x, -b_y, e_x - b_x, e_y - b_y)
    knee_d = _angle_between(-half - d_x, -d_y, e_x - d_x, e_y - d_y)
    return transmission, knee_b, knee_d


@dataclass(frozen=True)
class _Wrist:
    """Wrist pose in F_base (values or duals)."""

    rotation: list[list[ad.Scalar]]  # R_wrist^0, 3×3 nested lists of (N,) items
    translation: list[ad.Scalar]  # T_wrist^0, 3 items, m
    tilt: Array  # angle between G1G2 and x0, rad


def _wrist(
    fb1: _FiveBar, fb2: _FiveBar, direct: Sequence[ad.Scalar], q1: Array, q6: Array
) -> _Wrist:
    """Eqs. 12–16 from the two five-bars.

    Parameters
    ----------
    direct : list of 7 scalars or duals
        ``δq1, δq6, d31, d32, d41, d42, d5`` (m, rad).
    q1, q6 : ndarray, shape (N,)
        Linear guide (m) and probe rotation (rad).
    """
    dq1, dq6, d31, d32, d41, d42, d5 = direct
    g1_x = q1 + dq1 - d41 + d31  # plane 1 at x = q1 + δq1 − d41, G1 = E1 + d31 x̂0
    w_x = d41 + d42 - d31 - d32  # (G2 − G1)_x
    w_y, w_z = fb2.e_y - fb1.e_y, fb2.e_z - fb1.e_z
    norm = ad.sqrt(w_x * w_x + w_y * w_y + w_z * w_z)
    u_x, u_y, u_z = w_x / norm, w_y / norm, w_z / norm  # Eq. 12
    gamma = fb1.q_de + q6 + dq6
    cg, sg = ad.cos(gamma), ad.sin(gamma)
    alpha = ad.arcsin(u_y * cg + u_z * sg)  # Eq. 13
    beta = ad.atan2(u_y * sg - u_z * cg, u_x)  # Eq. 14 (DESIGN.md #6)
    ca, sa, cb, sb = ad.cos(alpha), ad.sin(alpha), ad.cos(beta), ad.sin(beta)
    # R = Rx(γ) Ry(β) Rz(α); first row from Ry(β) Rz(α), rows 2–3 rotated by Rx(γ)
    m1 = [sa, ca, 0.0 * ca]
    m2 = [-sb * ca, sb * sa, cb]
    rotation = [
        [cb * ca, -cb * sa, sb],
        [cg * m1[k] - sg * m2[k] for k in range(3)],
        [sg * m1[k] + cg * m2[k] for k in range(3)],
    ]
    arm = d41 + d5
    translation = [g1_x + rotation[0][0] * arm, fb1.e_y + rotation[1][0] * arm, fb1.e_z + rotation[2][0] * arm]  # Eq. 15
    with np.errstate(invalid="ignore"):
        tilt = np.arccos(np.clip(np.asarray(ad.value(u_x)), -1.0, 1.0))
    return _Wrist(rotation, translation, tilt)


class MedRUE(GravityRobot):
    """The MedRUE robot model (paper §2) with its workspace limits.

    The five-bars and the wrist are the kinematic model (:meth:`flange`, the wrist
    frame F_wrist in F_base); the base frame, sensor frame, tool frame and the
    gravity wrench (Eqs. 1, 17–22) are the generic core's, in its world-frame
    layout (:data:`~wrenchcal.robots.core.WORLD_LAYOUT`).

    Parameters
    ----------
    limits : MedRUELimits, optional
        Workspace limits; default those of the packaged ``medrue.toml``.
    """

    name = "medrue"
    params = MEDRUE_PARAMETERS
    joints = MEDRUE_JOINTS
    core = GravityCore(WORLD_LAYOUT, offset=_K)
    #: Exact ties (docs/model.md): the lever arm is p_G − p_S, so keep the sensor
    #: position (a drawing value that also places the tool) and identify the tool's
    #: centre of gravity; the bar length is d41 + d42 − d31 − d32, so identify d41
    #: (which also places the wrist), as the paper's Table 1 does.
    tie_preference = ("xS", "yS", "zS", "d42", "d31", "d32")
    #: The paper's simulation errors (uniform ±2 mm, ±1°) as one-sigma tolerances.
    tolerances = MEDRUE_TOLERANCES

    def __init__(self, limits: MedRUELimits | None = None) -> None:
        self.config = load_medrue_config()
        self.limits = limits if limits is not None else _limits_from_config(self.config)
        from wrenchcal.workspace import CartesianWorkspace

        self.workspace = CartesianWorkspace(whole=self.config["pools"]["whole"], target=self.config["pools"]["target"])
        self.joint_speeds = speeds_from_table(self.config.get("motion", {}), self.joints)

    def points(self, q: Array, p: Array | None = None) -> dict[str, Array]:
        """The mechanism's points in F_base, for checks and plots.

        Returns
        -------
        dict of str to ndarray, shape (N, 3)
            ``A1 B1 C1 D1 E1 G1 A2 … G2`` (m) and ``wrist_x`` — the wrist x axis
            ``R_wrist^0 e1`` (unit vectors).
        """
        q = self.check_joints(q)
        p = self.check_params(p)
        fb1, fb2, wrist = self._chain(q, [p[c] for c in _FIVE_BAR_COLS[1]], [p[c] for c in _FIVE_BAR_COLS[2]], [p[c] for c in _WRIST_COLS])
        out: dict[str, Array] = {}
        for i, fb in ((1, fb1), (2, fb2)):
            plane_x = q[:, 0] + p[_IDX["dq1"]] + (-1) ** i * p[_IDX[f"d4{i}"]]
            sin_t, cos_t, mid_y, mid_z = fb.plane
            for name, (x, y) in fb.local_points.items():
                base_y, base_z = _plane_to_base(x, y, sin_t, cos_t)
                out[f"{name}{i}"] = np.column_stack(np.broadcast_arrays(plane_x, ad.value(base_y + mid_y), ad.value(base_z + mid_z)))
        out["G1"] = out["E1"] + np.array([p[_IDX["d31"]], 0.0, 0.0])
        out["G2"] = out["E2"] - np.array([p[_IDX["d32"]], 0.0, 0.0])
        out["wrist_x"] = _stack33(wrist.rotation)[:, :, 0]
        return out

    def wrist_rotation(self, q: Array, p: Array | None = None) -> Array:
        """``R_base^world R_wrist^base`` (N, 3, 3): the wrist orientation in the world frame."""
        q = self.check_joints(q)
        p = self.check_params(p)
        return self.core.frames(p).r0 @ self.flange(q, p[:_K]).rotation

    def inverse(self, position: Array, rotation: Array, p: Array | None = None) -> "InverseResult":
        """Closed-form inverse kinematics; see :func:`medrue_inverse`."""
        return medrue_inverse(self, position, rotation, p)

    # -- kinematic model -----------------------------------------------------------
    def _chain(self, q: Array, geom1: list, geom2: list, direct: list) -> tuple[_FiveBar, _FiveBar, _Wrist]:
        with np.errstate(invalid="ignore", divide="ignore"):
            fb1 = _five_bar(geom1, q[:, 1], q[:, 2])
            fb2 = _five_bar(geom2, q[:, 3], q[:, 4])
            wrist = _wrist(fb1, fb2, direct, q[:, 0], q[:, 5])
        return fb1, fb2, wrist

    def flange(self, q: Array, p_kinematic: Array, jacobian: bool = False) -> FlangeResult:
        """The wrist frame in F_base (Eqs. 2–16) for joints ``q`` (N, 6).

        Parameters
        ----------
        q : ndarray, shape (N, 6)
            Joints ``q1`` (m), ``q2 … q6`` (rad).
        p_kinematic : ndarray, shape (27,)
            The five-bar, joint-offset and tool-part parameters, SI.
        jacobian : bool
            Also the twist-form Jacobian (27, 3, N): the five-bars and the wrist
            run on forward-mode duals; the wrist sees the five-bars only through
            ``E_1``, ``E_2`` and ``q_DE1``, so it is reseeded on those five values
            and the seven direct parameters and chained.

        Where a five-bar cannot close the pose is NaN and ``assembled`` is False.
        """
        p = p_kinematic
        if not jacobian:
            fb1, fb2, wrist = self._chain(q, [p[c] for c in _FIVE_BAR_COLS[1]], [p[c] for c in _FIVE_BAR_COLS[2]], [p[c] for c in _WRIST_COLS])
            assembled = fb1.closes & fb2.closes
            return FlangeResult(
                _stack33(wrist.rotation), np.stack([ad.value(x) for x in wrist.translation], axis=-1), assembled, assembled & self._within_limits(q, fb1, fb2, wrist)
            )
        n = q.shape[0]
        geom1 = [Dual.seed(p[c], k, 10) for k, c in enumerate(_FIVE_BAR_COLS[1])]
        geom2 = [Dual.seed(p[c], k, 10) for k, c in enumerate(_FIVE_BAR_COLS[2])]
        with np.errstate(invalid="ignore", divide="ignore"):
            fb1 = _five_bar(geom1, q[:, 1], q[:, 2])
            fb2 = _five_bar(geom2, q[:, 3], q[:, 4])
        width = 12
        e1_y, e1_z, q1_de = ad.as_dual(fb1.e_y), ad.as_dual(fb1.e_z), ad.as_dual(fb1.q_de)
        e2_y, e2_z = ad.as_dual(fb2.e_y), ad.as_dual(fb2.e_z)
        inner1 = dataclasses.replace(fb1, e_y=Dual.seed(e1_y.v, 0, width), e_z=Dual.seed(e1_z.v, 1, width), q_de=Dual.seed(q1_de.v, 4, width))
        inner2 = dataclasses.replace(fb2, e_y=Dual.seed(e2_y.v, 2, width), e_z=Dual.seed(e2_z.v, 3, width))
        direct = [Dual.seed(p[c], 5 + k, width) for k, c in enumerate(_WRIST_COLS)]
        with np.errstate(invalid="ignore", divide="ignore"):
            wrist = _wrist(inner1, inner2, direct, q[:, 0], q[:, 5])
        chain = [
            (np.array([0, 1, 4]), np.stack([e1_y.d, e1_z.d, q1_de.d]), _FIVE_BAR_COLS[1]),  # (3, 10, N)
            (np.array([2, 3]), np.stack([e2_y.d, e2_z.d]), _FIVE_BAR_COLS[2]),  # (2, 10, N)
        ]

        def to_params(d_inner: Array) -> Array:
            """Chain ∂/∂(wrist inputs) (k, 12, N) to ∂/∂p, parameter-major (27, k, N)."""
            out = np.zeros((_K, d_inner.shape[0], n))
            for inner_rows, d_fb, cols in chain:
                for j, col in enumerate(cols):
                    out[col] = sum(d_inner[:, e] * d_fb[k, j] for k, e in enumerate(inner_rows))
            out[_WRIST_COLS] = np.moveaxis(d_inner[:, 5:], 1, 0)
            return out

        def derivatives(items: Sequence[ad.Scalar]) -> Array:
            return np.stack([np.broadcast_to(ad.as_dual(x).d, (width, n)) for x in items])

        rotation = _stack33(wrist.rotation)
        translation = np.stack([ad.value(x) for x in wrist.translation], axis=-1)
        d_rotation = derivatives([x for row in wrist.rotation for x in row]).reshape(3, 3, width, n)
        d_translation = derivatives(wrist.translation)
        assembled = fb1.closes & fb2.closes
        valid = assembled & self._within_limits(q, fb1, fb2, wrist)
        return FlangeResult(rotation, translation, assembled, valid, to_params(rotation_vee(d_rotation, rotation)), to_params(d_translation))

    def _within_limits(self, q: Array, fb1: _FiveBar, fb2: _FiveBar, wrist: _Wrist) -> NDArray[np.bool_]:
        lim = self.limits
        ok = np.all((q >= lim.joint_min) & (q <= lim.joint_max), axis=1)
        with np.errstate(invalid="ignore"):
            for fb in (fb1, fb2):
                ok &= (fb.transmission >= lim.transmission_min) & (fb.transmission <= lim.transmission_max)
                ok &= (fb.knee_b >= lim.knee_min) & (fb.knee_b <= lim.knee_max)
                ok &= (fb.knee_d >= lim.knee_min) & (fb.knee_d <= lim.knee_max)
            ok &= wrist.tilt <= lim.tilt_max
        return ok


def _stack33(rows: list[list[ad.Scalar]]) -> Array:
    """Nested 3×3 lists of (N,) values (or duals) into an (N, 3, 3) array of values."""
    n = max(np.size(ad.value(x)) for row in rows for x in row)
    return np.stack([np.stack([np.broadcast_to(ad.value(x), (n,)) for x in row], axis=-1) for row in rows], axis=-2)


@dataclass(frozen=True)
class InverseResult:
    """Batched closed-form inverse kinematics.

    Attributes
    ----------
    q : ndarray, shape (N, 6)
        Joints ``q1`` (m), ``q2 … q6`` (rad); NaN rows where unreachable.
    reachable : ndarray of bool, shape (N,)
        True where both five-bars reach their ``E_i`` on the working mode and
        the bar ``G_1G_2`` points along ``+x0``.
    valid : ndarray of bool, shape (N,)
        ``reachable`` and within the workspace limits.
    """

    q: Array
    reachable: NDArray[np.bool_]
    valid: NDArray[np.bool_]


def _circle_intersection(
    c1_x: float | Array, c1_y: float | Array, r1: float, c2_x: Array, c2_y: Array, r2: float, side: float
) -> tuple[Array, Array, NDArray[np.bool_]]:
    """Intersection of circles (c1, r1) and (c2, r2) on one side of c1→c2.

    ``side = +1`` picks the point to the left of c1→c2, ``-1`` to the right.
    Returns the point (x, y) and a mask of where the circles intersect.
    """
    dx, dy = c2_x - c1_x, c2_y - c1_y
    dist2 = dx * dx + dy * dy
    dist = np.sqrt(dist2)
    along = (dist2 + r1 * r1 - r2 * r2) / (2.0 * dist)
    h2 = r1 * r1 - along * along
    ok = (h2 > 0.0) & (dist > 0.0)
    with np.errstate(invalid="ignore"):
        height = np.sqrt(h2)
    ux, uy = dx / dist, dy / dist
    return c1_x + along * ux - side * height * uy, c1_y + along * uy + side * height * ux, ok


def _frame_product(left: Array, rotation: Array, right: Array) -> Array:
    """``leftᵀ R_n rightᵀ`` for every ``R_n`` of ``rotation`` (N, 3, 3); ``left``, ``right`` (3, 3).

    Equal bit for bit to ``np.einsum("ji,njk,lk->nil", left, rotation, right)``
    (numpy's three-operand loop: for each ``j`` a sum over ``k`` of
    ``(left[j, i] R[n, j, k]) right[l, k]``, the partial sums added in ``j``
    order), at a tenth of its cost: the inverse kinematics of a pool draws
    every candidate pose through it.
    """
    entries = np.ascontiguousarray(rotation.transpose(1, 2, 0))  # (3, 3, N): contiguous rows of every entry
    out = np.zeros_like(entries)
    partial, term = np.empty_like(entries), np.empty_like(entries)
    scaled = np.empty((3, entries.shape[2]))
    for j in range(3):
        partial.fill(0.0)
        for k in range(3):
            np.multiply(left[j][:, None], entries[j, k][None, :], out=scaled)
            np.multiply(scaled[:, None, :], right[:, k][None, :, None], out=term)
            partial += term
        out += partial
    return np.ascontiguousarray(out.transpose(2, 0, 1))  # (N, 3, 3), C order as einsum's


def medrue_inverse(robot: MedRUE, position: Array, rotation: Array, p: Array | None = None) -> InverseResult:
    """Closed-form inverse kinematics of the MedRUE: tool pose -> joints.

    pose -> wrist pose (Eq. 1 inverted) -> ``G_1``, ``G_2`` (Eqs. 12, 15) ->
    ``E_1``, ``E_2`` -> two planar five-bar problems (circle intersections on the
    "elbows out" working mode: ``B_i`` to the right of ``A_i→E_i``, ``D_i`` to the
    left of ``C_i→E_i`` in F_i) -> ``q6`` from ``γ``.

    Parameters
    ----------
    robot : MedRUE
    position : ndarray, shape (N, 3)
        Tool-centre position in the world frame, m.
    rotation : ndarray, shape (N, 3, 3)
        Tool orientation in the world frame, ``R_tool^world``.
    p : ndarray, shape (49,), optional
        Parameters, SI; nominal if omitted.

    Returns
    -------
    InverseResult
    """
    position = np.asarray(position, dtype=float)
    rotation = np.asarray(rotation, dtype=float)
    if position.ndim == 1:
        position, rotation = position[None], rotation[None]
    if position.ndim != 2 or position.shape[1] != 3:
        raise ValueError(f"position must have shape (N, 3), got {position.shape}")
    if rotation.shape != (position.shape[0], 3, 3):
        raise ValueError(f"rotation must have shape ({position.shape[0]}, 3, 3), got {rotation.shape}")
    if not (np.all(np.isfinite(position)) and np.all(np.isfinite(rotation))):
        raise ValueError("position and rotation must be finite")
    p = robot.check_params(p)
    g = {name: p[_IDX[name]] for name in MEDRUE_PARAMETERS.names}
    frames = robot.core.frames(p)
    # wrist pose in F_base: A_wrist^0 = (A_base^world)⁻¹ A_tool^world (A_sensor^wrist A_tool^sensor)⁻¹
    r0 = frames.r0
    r_sensor_tool = frames.rs @ frames.rt
    r_wrist = _frame_product(r0, rotation, r_sensor_tool)
    tool_in_wrist = frames.tool_in_flange
    t_wrist = (position - frames.t0) @ r0 - r_wrist @ tool_in_wrist
    u = r_wrist[:, :, 0]
    _, _, gamma = euler_xyz_angles(r_wrist)
    bar_x = g["d41"] + g["d42"] - g["d31"] - g["d32"]
    with np.errstate(invalid="ignore", divide="ignore"):
        g1 = t_wrist - (g["d41"] + g["d5"]) * u
        g2 = g1 + (bar_x / u[:, 0])[:, None] * u
    reachable = u[:, 0] > 0.0
    q = np.full((position.shape[0], 6), np.nan)
    q[:, 0] = g1[:, 0] - g["dq1"] + g["d41"] - g["d31"]
    q_de1 = np.full(position.shape[0], np.nan)  # set by the first five-bar
    for i, target in ((1, g1), (2, g2)):
        a_y, a_z, c_y, c_z = (g[f"A{i}y"], g[f"A{i}z"], g[f"C{i}y"], g[f"C{i}z"])
        l1, l2, l3, l4 = (g[f"L{i}{k}"] for k in range(1, 5))
        span = math.hypot(c_y - a_y, c_z - a_z)
        sin_t, cos_t = (c_y - a_y) / span, (c_z - a_z) / span
        rel_y, rel_z = target[:, 1] - (a_y + c_y) / 2, target[:, 2] - (a_z + c_z) / 2
        e_x = -sin_t * rel_y - cos_t * rel_z  # inverse of Eq. 10
        e_y = cos_t * rel_y - sin_t * rel_z
        with np.errstate(invalid="ignore", divide="ignore"):
            b_x, b_y, ok_b = _circle_intersection(span / 2, 0.0, l1, e_x, e_y, l2, side=-1.0)
            d_x, d_y, ok_d = _circle_intersection(-span / 2, 0.0, l3, e_x, e_y, l4, side=+1.0)
        # Eq. 8 assembles E on the left of D→B: the pair (B, D) must agree
        assembles = (b_x - d_x) * (e_y - d_y) - (b_y - d_y) * (e_x - d_x) > 0.0
        reachable &= ok_b & ok_d & assembles
        q[:, 2 * i - 1] = np.arctan2(b_y, b_x - span / 2) - g[f"dq{2 * i}"]
        q[:, 2 * i] = np.arctan2(d_y, d_x + span / 2) - g[f"dq{2 * i + 1}"]
        if i == 1:
            de_x, de_y = e_x - d_x, e_y - d_y
            q_de1 = np.arctan2(-cos_t * de_x - sin_t * de_y, -sin_t * de_x + cos_t * de_y)
    q[:, 5] = _wrap(gamma - q_de1 - g["dq6"])
    q[:, 1:5] = _wrap(q[:, 1:5])
    q[~reachable] = np.nan
    valid = reachable.copy()
    if np.any(reachable):  # the flange's validity is forward(q, p).valid, without the tool and wrench
        valid[reachable] = robot.flange(q[reachable], p[:_K]).valid
    return InverseResult(q, reachable, valid)


def _wrap(angle: Array) -> Array:
    """Angles wrapped to (−π, π]."""
    return np.pi - np.mod(np.pi - angle, 2.0 * np.pi)
