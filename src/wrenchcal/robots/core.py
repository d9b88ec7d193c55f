"""The generic gravity-wrench core shared by every robot.

A kinematic model supplies only the pose of its flange (the link that carries
the sensor; the MedRUE's wrist) in the robot's base frame, ``R_f (N, 3, 3)`` and
``t_f (N, 3)``, and its exact Jacobian with respect to the model's own parameters
in twist form (``∂R_f/∂p_k = [ω_k]× R_f``, ``∂t_f/∂p_k = v_k``, both in the base
frame). This module adds the rest, the same for every robot:

* **mounting** — the base's orientation ``R_0 = R(α0, β0, γ0)`` with respect to
  the world, whose ``−z`` is gravity (``R(α, β, γ) = Rx(γ) Ry(β) Rz(α)``); with
  ``world_frame`` the base also has a position ``(x0, y0, z0)`` and positions are
  reported in the world frame (the MedRUE, paper Eq. 1); without it positions
  and orientations are reported in the base frame and ``R_0`` only turns
  gravity (a serial arm: gravity in the base frame is ``R_0ᵀ [0, 0, −1]``);
* **sensor mounting** — the sensor frame in the flange frame, ``R_S = R(αS, βS, γS)``,
  ``p_S = (xS, yS, zS)``;
* **tool** — mass ``m`` and centre of gravity ``p_G = (xG, yG, zG)`` in the flange
  frame; with ``tool_frame`` a tool frame ``(xT … γT)`` in the sensor frame whose
  origin is the reported point, else a fixed tool centre point ``tcp`` (sensor
  frame), which gravity cannot see and so is data, not a parameter;
* **gravity wrench** in the sensor frame (paper Eqs. 17–22):
  ``f_f = R_fᵀ R_0ᵀ [0, 0, −m g]ᵀ``, ``f_s = R_Sᵀ f_f``,
  ``τ_s = R_Sᵀ ((p_G − p_S) × f_f)``: the lever arm enters only as ``p_G − p_S``
  (an exact tie the identifiability analysis finds);
* the sensor bias is not here: it is an additive offset the calibration fits.

The robot's parameter vector is the kinematic model's parameters followed by
the core's, in the order of :meth:`GravityCore.names`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np
from numpy.typing import NDArray

from wrenchcal.params import Kind, Parameter
from wrenchcal.rotations import euler_xyz, euler_xyz_with_derivatives, skew

Array = NDArray[np.float64]

#: Gravitational acceleration, m/s².
GRAVITY = 9.81

#: Core parameters: name, group, kind, in order (those of a layout are a subsequence).
_Row = tuple[str, str, Kind]
_BASE_POSITION: list[_Row] = [("x0", "base", "length"), ("y0", "base", "length"), ("z0", "base", "length")]
_BASE_ROTATION: list[_Row] = [("alpha0", "base", "angle"), ("beta0", "base", "angle"), ("gamma0", "base", "angle")]
_TOOL_FRAME: list[_Row] = [(f"{c}T", "tool frame", "length") for c in "xyz"] + [(f"{c}T", "tool frame", "angle") for c in ("alpha", "beta", "gamma")]
_SENSOR_FRAME: list[_Row] = [(f"{c}S", "sensor frame", "length") for c in "xyz"] + [(f"{c}S", "sensor frame", "angle") for c in ("alpha", "beta", "gamma")]
_GRAVITY: list[_Row] = [("xG", "gravity", "length"), ("yG", "gravity", "length"), ("zG", "gravity", "length"), ("m", "gravity", "mass")]

#: Names of the sensor position, the centre of gravity and the mass (every layout has them).
SENSOR_POSITION: tuple[str, str, str] = ("xS", "yS", "zS")
SENSOR_ROTATION: tuple[str, str, str] = ("alphaS", "betaS", "gammaS")
CENTRE_OF_GRAVITY: tuple[str, str, str] = ("xG", "yG", "zG")
MASS = "m"
MOUNTING_ROTATION: tuple[str, str, str] = ("alpha0", "beta0", "gamma0")


@dataclass(frozen=True)
class CoreLayout:
    """Which optional parts of the core a robot has.

    Attributes
    ----------
    world_frame : bool
        The base has a position ``x0, y0, z0`` and positions are reported in the
        world frame; else in the base frame, and the mounting only turns gravity.
    tool_frame : bool
        The tool frame ``xT … gammaT`` is a parameter; else the tool centre point
        is the fixed ``tcp`` of :class:`GravityCore`.
    """

    world_frame: bool
    tool_frame: bool

    def table(self) -> list[tuple[str, str, Kind]]:
        """``(name, group, kind)`` of the core parameters of this layout, in order."""
        rows = (_BASE_POSITION if self.world_frame else []) + _BASE_ROTATION
        rows += _TOOL_FRAME if self.tool_frame else []
        return rows + _SENSOR_FRAME + _GRAVITY


#: The MedRUE's layout (paper Eq. 1: world frame, tool frame parameters).
WORLD_LAYOUT = CoreLayout(world_frame=True, tool_frame=True)
#: A serial arm's layout: positions in its base frame, a fixed tool centre point.
ARM_LAYOUT = CoreLayout(world_frame=False, tool_frame=False)


def core_parameters(layout: CoreLayout, nominal: Mapping[str, float]) -> list[Parameter]:
    """The core's :class:`Parameter` list; ``nominal`` (SI) by name, 0 where absent."""
    unknown = sorted(set(nominal) - {name for name, _, _ in layout.table()})
    if unknown:
        raise ValueError(f"not core parameters of this layout: {', '.join(unknown)}")
    return [Parameter(name, group, kind, float(nominal.get(name, 0.0))) for name, group, kind in layout.table()]


def gravity_direction_angles(gravity: Array) -> tuple[float, float]:
    """``(β0, γ0)`` (rad) with ``α0 = 0`` such that gravity in the base frame is ``gravity``.

    ``R_0ᵀ [0, 0, −1]`` with ``R_0 = Rx(γ0) Ry(β0)`` is
    ``(sin β0 cos γ0, −sin γ0, −cos β0 cos γ0)``.

    Raises
    ------
    ValueError
        For a zero or non-finite vector.
    """
    g = np.asarray(gravity, dtype=float)
    norm = float(np.linalg.norm(g)) if g.shape == (3,) else 0.0
    if not (math.isfinite(norm) and norm > 0.0):
        raise ValueError(f"gravity must be a finite, non-zero 3-vector, got {gravity!r}")
    up = -g / norm
    gamma = math.asin(max(-1.0, min(1.0, float(up[1]))))
    beta = math.atan2(-float(up[0]), float(up[2]))
    return beta, gamma


@dataclass(frozen=True)
class CoreFrames:
    """The core's constant frames at one parameter vector, SI."""

    r0: Array  # base orientation in the world, (3, 3)
    t0: Array  # base position in the world (zero without world_frame), (3,)
    rs: Array  # sensor frame in the flange frame
    ts: Array
    rt: Array  # tool frame in the sensor frame
    tt: Array
    pg: Array  # centre of gravity in the flange frame
    gravity_world: Array  # [0, 0, −m g], N

    @property
    def tool_in_flange(self) -> Array:
        """The tool centre in the flange frame, m, (3,)."""
        return self.ts + self.rs @ self.tt

    @property
    def gravity_base(self) -> Array:
        """The tool's weight in the base frame, N, (3,)."""
        return self.r0.T @ self.gravity_world


class GravityCore:
    """Mounting, sensor mounting, tool and gravity wrench, on top of a flange pose.

    Parameters
    ----------
    layout : CoreLayout
    offset : int
        Index of the first core parameter in the robot's vector (the number of
        kinematic parameters before it).
    tcp : ndarray, shape (3,), optional
        Fixed tool centre point in the sensor frame, m (layouts without a tool frame).
    """

    def __init__(self, layout: CoreLayout, offset: int, tcp: Array | None = None) -> None:
        self.layout = layout
        self.offset = offset
        self.names: tuple[str, ...] = tuple(name for name, _, _ in layout.table())
        self.index: dict[str, int] = {name: offset + k for k, name in enumerate(self.names)}
        self.tcp = np.zeros(3) if tcp is None else np.asarray(tcp, dtype=float)
        if layout.tool_frame and tcp is not None:
            raise ValueError("a layout with tool-frame parameters takes no fixed tcp")

    def _get(self, p: Array, name: str) -> float:
        return float(p[self.index[name]])

    def frames(self, p: Array) -> CoreFrames:
        """The constant frames at the robot's parameter vector ``p`` (P,)."""
        g = {name: p[i] for name, i in self.index.items()}
        t0 = np.array([g["x0"], g["y0"], g["z0"]]) if self.layout.world_frame else np.zeros(3)
        if self.layout.tool_frame:
            rt, tt = euler_xyz(g["alphaT"], g["betaT"], g["gammaT"]), np.array([g["xT"], g["yT"], g["zT"]])
        else:
            rt, tt = np.eye(3), self.tcp
        return CoreFrames(
            r0=euler_xyz(g["alpha0"], g["beta0"], g["gamma0"]),
            t0=t0,
            rs=euler_xyz(g["alphaS"], g["betaS"], g["gammaS"]),
            ts=np.array([g["xS"], g["yS"], g["zS"]]),
            rt=rt,
            tt=tt,
            pg=np.array([g["xG"], g["yG"], g["zG"]]),
            gravity_world=np.array([0.0, 0.0, -g["m"] * GRAVITY]),
        )

    # -- values ------------------------------------------------------------------
    def position(self, rotation: Array, translation: Array, frames: CoreFrames) -> Array:
        """Tool centre (N, 3), m: world frame with ``world_frame``, else base frame."""
        flange_point = translation + rotation @ frames.tool_in_flange
        if not self.layout.world_frame:
            return flange_point
        return flange_point @ frames.r0.T + frames.t0

    def tool_rotation(self, rotation: Array, frames: CoreFrames) -> Array:
        """Tool orientation (N, 3, 3) in the frame of :meth:`position`."""
        local = rotation @ (frames.rs @ frames.rt)
        return frames.r0 @ local if self.layout.world_frame else local

    def wrench(self, rotation: Array, frames: CoreFrames) -> Array:
        """Gravity wrench in the sensor frame (N, 6), N and N·m."""
        f_flange = np.einsum("nij,i->nj", rotation, frames.gravity_base)
        arm = frames.pg - frames.ts
        force = f_flange @ frames.rs
        torque = np.cross(arm, f_flange) @ frames.rs
        return np.concatenate([force, torque], axis=1)

    # -- Jacobians (parameter-major) -----------------------------------------------
    def position_jacobian(
        self, p: Array, rotation: Array, translation: Array, omega: Array, velocity: Array, frames: CoreFrames, n_params: int
    ) -> Array:
        """∂position/∂p, parameter-major (P, 3, N).

        Parameters
        ----------
        omega, velocity : ndarray, shape (K, 3, N)
            The flange's twist-form Jacobian for the K kinematic parameters.
        """
        n = rotation.shape[0]
        out = np.zeros((n_params, 3, n))
        lever = (rotation @ frames.tool_in_flange).T  # (3, N)
        # R0 (v + ω × lever) = R0 v + (R0 L) ω with L = −[lever]× per configuration
        outer_r = frames.r0 if self.layout.world_frame else np.eye(3)
        k = omega.shape[0]
        l_map = np.einsum("ij,jkn->ikn", outer_r, -_skew_columns(lever), optimize=True)  # (3, 3, N)
        np.einsum("ijn,kjn->kin", l_map, omega, out=out[:k])
        out[:k] += np.einsum("ij,kjn->kin", outer_r, velocity, optimize=True) if self.layout.world_frame else velocity
        idx = self.index
        outer = frames.r0 @ rotation if self.layout.world_frame else rotation  # (N, 3, 3)
        if self.layout.world_frame:
            flange_point = translation + lever.T
            _, da, db, dg = euler_xyz_with_derivatives(*(p[idx[n_]] for n_ in MOUNTING_ROTATION))
            for name, dr in zip(MOUNTING_ROTATION, (da, db, dg)):
                out[idx[name]] = dr @ flange_point.T
            for j, name in enumerate(("x0", "y0", "z0")):
                out[idx[name], j] = 1.0
        for j, name in enumerate(SENSOR_POSITION):
            out[idx[name]] = outer[:, :, j].T
        _, da, db, dg = euler_xyz_with_derivatives(*(p[idx[n_]] for n_ in SENSOR_ROTATION))
        for name, dr in zip(SENSOR_ROTATION, (da, db, dg)):
            out[idx[name]] = (outer @ (dr @ frames.tt)).T
        if self.layout.tool_frame:
            outer_s = outer @ frames.rs
            for j, name in enumerate(("xT", "yT", "zT")):
                out[idx[name]] = outer_s[:, :, j].T
        return out

    def wrench_jacobian(self, p: Array, rotation: Array, omega: Array, frames: CoreFrames, n_params: int) -> Array:
        """∂wrench/∂p, parameter-major (P, 6, N); ``omega`` (K, 3, N) as in :meth:`position_jacobian`."""
        n = rotation.shape[0]
        out = np.zeros((n_params, 6, n))
        idx = self.index
        gravity_base = frames.gravity_base
        f_flange = np.einsum("nij,i->nj", rotation, gravity_base)  # (N, 3)
        arm = frames.pg - frames.ts
        rs = frames.rs
        wrench_map = np.vstack([rs.T, rs.T @ skew(arm)])  # f_s = R_Sᵀ f_f, τ_s = R_Sᵀ [p_G − p_S]× f_f
        # flange rotation: dR = [ω]× R, so df_f = dRᵀ h = R_fᵀ (h × ω) and the wrench
        # changes by M ω with M = W R_fᵀ [h]× (6, 3) per configuration
        r_h = np.einsum("nji,jk->nik", rotation, skew(gravity_base), optimize=True)  # R_fᵀ [h]×, (N, 3, 3)
        m = np.ascontiguousarray(np.einsum("ij,njk->ikn", wrench_map, r_h, optimize=True))  # (6, 3, N)
        np.einsum("ijn,kjn->kin", m, omega, out=out[: omega.shape[0]])
        _, da, db, dg = euler_xyz_with_derivatives(*(p[idx[n_]] for n_ in MOUNTING_ROTATION))
        for name, dr in zip(MOUNTING_ROTATION, (da, db, dg)):
            df = np.einsum("nij,i->jn", rotation, dr.T @ frames.gravity_world)
            out[idx[name]] = wrench_map @ df
        df = np.einsum("nij,i->jn", rotation, frames.r0.T @ np.array([0.0, 0.0, -GRAVITY]))
        out[idx[MASS]] = wrench_map @ df
        # lever arm p_G − p_S: ∂(a × f)/∂a = −[f]×
        lever = -(rs.T @ skew(f_flange))  # (N, 3, 3)
        for j, name in enumerate(CENTRE_OF_GRAVITY):
            out[idx[name], 3:] = lever[:, :, j].T
        for j, name in enumerate(SENSOR_POSITION):
            out[idx[name], 3:] = -lever[:, :, j].T
        _, da, db, dg = euler_xyz_with_derivatives(*(p[idx[n_]] for n_ in SENSOR_ROTATION))
        torque_flange = np.cross(arm, f_flange)
        for name, dr in zip(SENSOR_ROTATION, (da, db, dg)):
            out[idx[name], :3] = dr.T @ f_flange.T
            out[idx[name], 3:] = dr.T @ torque_flange.T
        return out


def _skew_columns(v: Array) -> Array:
    """The cross-product matrices ``[v_n]×`` (3, 3, N) of the columns of ``v`` (3, N)."""
    zero = np.zeros_like(v[0])
    return np.array([[zero, -v[2], v[1]], [v[2], zero, -v[0]], [-v[1], v[0], zero]])


def rotation_vee(d_rotation: Array, rotation: Array) -> Array:
    """Angular parts ``ω`` (3, K, N) of rotation derivatives ``dR`` (3, 3, K, N) at ``R`` (N, 3, 3).

    ``[ω]× = dR Rᵀ`` (skew-symmetric for an exact derivative; the symmetric
    round-off part is dropped): ``ω_x = (m_21 − m_12)/2`` etc. with
    ``m_il = Σ_j dR_ij R_lj``.
    """
    r = rotation.transpose(1, 2, 0)  # r[l, j] is (N,)

    def m(i: int, l: int) -> Array:
        return d_rotation[i, 0] * r[l, 0] + d_rotation[i, 1] * r[l, 1] + d_rotation[i, 2] * r[l, 2]

    return 0.5 * np.stack([m(2, 1) - m(1, 2), m(0, 2) - m(2, 0), m(1, 0) - m(0, 1)])
