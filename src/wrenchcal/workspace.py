"""Configuration pools: the whole workspace Ω and the target workspace Ω_t.

Paper §4 step 2, §4.3 and Figure 6: Ω holds 40,000 configurations uniformly
distributed in Cartesian position over the whole workspace on three layers, with
several orientations per position; Ω_t holds 336 configurations uniformly
distributed in the box where the patient's leg lies, none of them in Ω.

Two samplers, chosen by the robot's typed workspace data:

* :class:`CartesianWorkspace` — tool poses in Cartesian space through a
  closed-form inverse kinematics (the MedRUE, whose valid configurations are a
  thin set in joint space), described below;
* :class:`JointBoxWorkspace` — joint vectors uniform in a box (serial arms):
  Ω and Ω_t are two independent draws; a draw is kept when it is valid (joint
  limits) and its tool centre and the origins of its joints after the first are
  at least ``min_height`` above the mounting plane (``z`` of the base frame: the
  floor, wall or ceiling the arm stands on). Self-collisions are not checked:
  look at a plan in a simulator before running it.

Cartesian sampling (a wrenchcal decision, the paper gives none):

* Ω: on each layer ``z``, positions are drawn uniformly in the rectangle
  ``x × y``; for each position, ``orientations_per_position`` tool orientations
  are drawn uniformly in the Euler-angle box ``α × β × γ`` and kept when the
  inverse kinematics gives a valid configuration (rejection sampling, at most
  ``max_tries_per_orientation`` tries each). A position where an orientation
  cannot be found is dropped whole and counted, so every kept position carries
  the same number of orientations and positions stay uniform over the part of
  the layer the robot reaches.
* Ω_t: a regular grid of positions in the target box, one orientation each,
  drawn from the target's orientation box by rejection; a grid point that
  cannot be reached is an error in the workspace data.

All limits and counts are data (the robot's TOML file). The same generator seed
gives the same pools.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import partial
from typing import TYPE_CHECKING, Any, Callable, Final, Protocol, TypeVar

import numpy as np
from numpy.typing import NDArray

from wrenchcal.errors import InputError
from wrenchcal.rotations import euler_xyz, euler_xyz_angles

if TYPE_CHECKING:
    from wrenchcal.robots.base import ForwardResult

Array = NDArray[np.float64]
Progress = Callable[[int, int], None]

_MM = 1e-3
_DEG = math.pi / 180.0
#: Slack of :meth:`CartesianWorkspace.contains` on every limit (m or rad): a sampled pose on a layer stays inside.
_CONTAINS_ATOL = 1e-9


class InverseSolution(Protocol):
    """What pool sampling reads of an inverse-kinematics result."""

    @property
    def q(self) -> Array: ...  # noqa: E704

    @property
    def valid(self) -> NDArray[np.bool_]: ...  # noqa: E704


class InverseKinematics(Protocol):
    """What pool sampling needs of a robot: a batched, validity-checked IK."""

    def inverse(self, position: Array, rotation: Array, p: Array | None = None) -> InverseSolution: ...  # noqa: E704


@dataclass(frozen=True)
class ConfigurationPool:
    """A set of configurations with the tool poses they were sampled at.

    Attributes
    ----------
    name : str
        ``"whole"`` (Ω) or ``"target"`` (Ω_t).
    q : ndarray, shape (N, n_joints)
        Joints, SI (m, rad), at nominal parameters.
    position : ndarray, shape (N, 3)
        Tool-centre position in the world frame at nominal parameters, m.
    orientation : ndarray, shape (N, 3)
        Tool orientation ``(α, β, γ)`` in the world frame, rad.
    layer : ndarray of int, shape (N,)
        Layer index (Ω) or grid z index (Ω_t).
    dropped_positions : int
        Positions drawn but dropped because no valid orientation was found.
    """

    name: str
    q: Array
    position: Array
    orientation: Array
    layer: NDArray[np.int_]
    dropped_positions: int

    def __len__(self) -> int:
        return self.q.shape[0]


def _range(section: dict, key: str, factor: float) -> tuple[float, float]:
    low, high = section[key]
    if not (math.isfinite(low) and math.isfinite(high) and low <= high):
        raise ValueError(f"workspace: {key} must be [min, max] with min <= max, got {section[key]}")
    return low * factor, high * factor


def _draw_orientations(section: dict, rng: np.random.Generator, count: int) -> Array:
    ranges = [_range(section, key, _DEG) for key in ("alpha_deg", "beta_deg", "gamma_deg")]
    return np.column_stack([rng.uniform(low, high, count) for low, high in ranges])


POSE_PART: Final[int] = 8192
"""Configurations evaluated together by one call of the robot's inverse or forward kinematics
while a pool is sampled: the call's arrays stay in the processor's cache (a third faster than
one call on a 300,000-pose batch)."""

THREADED_POSES_FROM: Final[int] = 50_000
"""Batches of more configurations share their parts among threads (:func:`wrenchcal.design.pass_threads`):
a 10⁶-configuration pool's kinematics then takes about half the time on two cores."""

PartResult = TypeVar("PartResult")


def _in_parts(count: int, solve: Callable[[slice], PartResult]) -> list[PartResult]:
    """``solve(part)`` for the contiguous parts of :data:`POSE_PART` of ``range(count)``, in order.

    In threads for a batch of more than :data:`THREADED_POSES_FROM` (numpy
    releases the GIL in its loops).  The kinematics of one configuration does
    not depend on the others, so the joined results are the same, bit for bit,
    whatever the parts and threads.
    """
    from wrenchcal.design import map_in_threads, pass_threads  # here: sampling a small pool needs no DETMAX

    parts = [slice(start, min(start + POSE_PART, count)) for start in range(0, count, POSE_PART)]
    return map_in_threads(solve, parts, pass_threads(None, count, THREADED_POSES_FROM))


def _inverse(robot: InverseKinematics, position: Array, angles: Array) -> tuple[Array, NDArray[np.bool_]]:
    """Joints (K, n) and validity (K,) of the poses ``position`` (K, 3), orientations ``angles`` (K, 3) rad, in parts (:func:`_in_parts`)."""

    def solve(part: slice) -> tuple[Array, NDArray[np.bool_]]:
        a = angles[part]
        result = robot.inverse(position[part], euler_xyz(a[:, 0], a[:, 1], a[:, 2]))
        return result.q, result.valid

    solved = _in_parts(position.shape[0], solve)
    if len(solved) == 1:
        return solved[0]
    return np.concatenate([q for q, _ in solved]), np.concatenate([valid for _, valid in solved])


def _orientations_for(
    robot: InverseKinematics, section: dict, position: Array, per_position: int, rng: np.random.Generator
) -> tuple[Array, Array, NDArray[np.bool_]]:
    """For each position (M, 3), ``per_position`` valid orientations by rejection.

    Returns joints (M, per_position, n), orientations (M, per_position, 3) and a
    mask (M,) of the positions that got all of them.
    """
    tries = int(section["max_tries_per_orientation"])
    m = position.shape[0]
    found_q: Array | None = None
    found_angles = np.full((m, per_position, 3), np.nan)
    filled = np.zeros((m, per_position), dtype=bool)
    for _ in range(tries):
        todo_pos, todo_slot = np.nonzero(~filled)
        if todo_pos.size == 0:
            break
        angles = _draw_orientations(section, rng, todo_pos.size)
        q, ok = _inverse(robot, position[todo_pos], angles)
        if found_q is None:
            found_q = np.full((m, per_position, q.shape[1]), np.nan)
        found_q[todo_pos[ok], todo_slot[ok]] = q[ok]
        found_angles[todo_pos[ok], todo_slot[ok]] = angles[ok]
        filled[todo_pos[ok], todo_slot[ok]] = True
    assert found_q is not None  # tries >= 1 is checked by the callers
    return found_q, found_angles, np.all(filled, axis=1)


def whole_workspace_pool(
    robot: InverseKinematics, config: dict, rng: np.random.Generator, progress: Progress | None = None
) -> ConfigurationPool:
    """Sample Ω from the ``[pools.whole]`` section of a robot's workspace data.

    Parameters
    ----------
    robot : object with ``inverse(position, rotation)``
    config : dict
        The ``[pools.whole]`` table (file units).
    rng : numpy.random.Generator
    progress : callable(done, total), optional

    Returns
    -------
    ConfigurationPool
        Exactly ``configurations`` entries, layers in turn.
    """
    total = int(config["configurations"])
    per_position = int(config["orientations_per_position"])
    layers = [z * _MM for z in config["layers_z_mm"]]
    if total < 1 or per_position < 1 or not layers or int(config["max_tries_per_orientation"]) < 1:
        raise ValueError("workspace: configurations, orientations_per_position, layers_z_mm and max_tries_per_orientation must be positive")
    x_range, y_range = _range(config, "x_mm", _MM), _range(config, "y_mm", _MM)
    positions_needed = math.ceil(total / per_position)
    per_layer = [positions_needed // len(layers) + (1 if k < positions_needed % len(layers) else 0) for k in range(len(layers))]
    q_parts, pos_parts, ang_parts, layer_parts = [], [], [], []
    dropped = 0
    done = 0
    for k, (z, wanted) in enumerate(zip(layers, per_layer)):
        kept = 0
        for _attempt in range(100):
            if kept >= wanted:
                break
            batch = wanted - kept
            pos = np.column_stack([rng.uniform(*x_range, batch), rng.uniform(*y_range, batch), np.full(batch, z)])
            q, angles, ok = _orientations_for(robot, config, pos, per_position, rng)
            dropped += int(np.count_nonzero(~ok))
            q_parts.append(q[ok].reshape(-1, q.shape[2]))
            ang_parts.append(angles[ok].reshape(-1, 3))
            pos_parts.append(np.repeat(pos[ok], per_position, axis=0))
            layer_parts.append(np.full(int(np.count_nonzero(ok)) * per_position, k))
            kept += int(np.count_nonzero(ok))
            done += int(np.count_nonzero(ok)) * per_position
            if progress is not None:
                progress(min(done, total), total)
        if kept < wanted:
            raise ValueError(f"workspace: layer z = {z / _MM:g} mm is almost unreachable; move it or widen the limits")
    return ConfigurationPool(
        name="whole",
        q=np.concatenate(q_parts)[:total],
        position=np.concatenate(pos_parts)[:total],
        orientation=np.concatenate(ang_parts)[:total],
        layer=np.concatenate(layer_parts)[:total],
        dropped_positions=dropped,
    )


def target_workspace_pool(robot: InverseKinematics, config: dict, rng: np.random.Generator) -> ConfigurationPool:
    """Sample Ω_t from the ``[pools.target]`` section: a grid, one orientation per point.

    Raises
    ------
    ValueError
        If a grid point has no valid orientation in the target's orientation box.
    """
    counts = [int(c) for c in config["grid"]]
    if len(counts) != 3 or min(counts) < 1 or int(config["max_tries_per_orientation"]) < 1:
        raise ValueError("workspace: target grid must be three positive counts and max_tries_per_orientation positive")
    axes = [np.linspace(*_range(config, key, _MM), c) for key, c in zip(("x_mm", "y_mm", "z_mm"), counts)]
    gx, gy, gz = np.meshgrid(*axes, indexing="ij")
    pos = np.column_stack([gx.ravel(), gy.ravel(), gz.ravel()])
    q, angles, ok = _orientations_for(robot, config, pos, 1, rng)
    if not np.all(ok):
        bad = pos[~ok][0] / _MM
        raise ValueError(f"workspace: target point ({bad[0]:g}, {bad[1]:g}, {bad[2]:g}) mm is unreachable in the target orientations")
    layer = np.broadcast_to(np.arange(counts[2]), (counts[0], counts[1], counts[2])).ravel()
    return ConfigurationPool("target", q[:, 0], pos, angles[:, 0], layer.copy(), 0)


def disjoint(pool: ConfigurationPool, other: ConfigurationPool, atol: float = 1e-9) -> bool:
    """True when no configuration of ``pool`` equals one of ``other`` (joints within ``atol``)."""
    a = np.round(pool.q / atol).astype(np.int64)
    b = np.round(other.q / atol).astype(np.int64)
    seen = {row.tobytes() for row in a}
    return not any(row.tobytes() in seen for row in b)


@dataclass(frozen=True)
class CartesianWorkspace:
    """Pools sampled in Cartesian space through the robot's inverse kinematics.

    Attributes
    ----------
    whole, target : dict
        The ``[pools.whole]`` and ``[pools.target]`` tables of the robot's data
        (file units), see :func:`whole_workspace_pool` and :func:`target_workspace_pool`.
    """

    whole: dict
    target: dict

    def pools(
        self, robot: InverseKinematics, pool_size: int | None, rng: np.random.Generator, progress: Progress | None = None
    ) -> tuple[ConfigurationPool, ConfigurationPool]:
        """Ω (``pool_size`` configurations, default the data's) and Ω_t, from one generator."""
        whole_config = dict(self.whole)
        if pool_size is not None:
            whole_config["configurations"] = pool_size
        whole = whole_workspace_pool(robot, whole_config, rng, progress)
        return whole, target_workspace_pool(robot, dict(self.target), rng)

    def contains(self, robot: ForwardModel, q: Array) -> NDArray[np.bool_]:
        """Which configurations ``q`` (N, n_joints) SI lie in Ω's limits, at nominal parameters, (N,).

        The tool centre inside Ω's ``x`` and ``y`` ranges and between its lowest
        and highest layer ``z``; the tool orientation's Euler angles ``(α, β, γ)``
        (:func:`~wrenchcal.rotations.euler_xyz_angles`) inside Ω's ranges (``γ``
        modulo 360°). Mechanism limits are the robot's ``forward(q).valid``,
        not checked here. Every configuration of Ω is contained.
        """
        config = self.whole
        result = robot.forward(q)
        if result.rotation is None:
            raise TypeError("workspace: a Cartesian workspace needs a forward model that reports the tool orientation")
        position = result.position
        layers = [z * _MM for z in config["layers_z_mm"]]
        ok = np.ones(position.shape[0], dtype=bool)
        for axis, (low, high) in enumerate((_range(config, "x_mm", _MM), _range(config, "y_mm", _MM), (min(layers), max(layers)))):
            ok &= (position[:, axis] >= low - _CONTAINS_ATOL) & (position[:, axis] <= high + _CONTAINS_ATOL)
        for key, angle in zip(("alpha_deg", "beta_deg", "gamma_deg"), euler_xyz_angles(result.rotation)):
            low, high = _range(config, key, _DEG)
            if high - low >= 2 * math.pi:
                continue
            ok &= np.mod(angle - low + _CONTAINS_ATOL, 2 * math.pi) <= high - low + 2 * _CONTAINS_ATOL  # a range may wrap (150° to 210°)
        return ok


class ForwardModel(Protocol):
    """What joint-box sampling needs of a robot: a batched forward model with validity."""

    def forward(self, q: Array, p: Array | None = None) -> ForwardResult: ...  # noqa: E704


class WorkspaceSampler(Protocol):
    """What a robot's ``workspace`` is: the sampler of its pools Ω and Ω_t.

    The robot is the one the sampler belongs to (:class:`CartesianWorkspace`
    needs its inverse kinematics, :class:`JointBoxWorkspace` its forward model).
    """

    def pools(  # noqa: E704
        self, robot: Any, pool_size: int | None, rng: np.random.Generator, progress: Progress | None = None
    ) -> tuple[ConfigurationPool, ConfigurationPool]: ...

    def contains(self, robot: Any, q: Array) -> NDArray[np.bool_]: ...  # noqa: E704


@dataclass(frozen=True)
class JointBoxWorkspace:
    """Pools of joint vectors drawn uniformly in a box (serial arms).

    Attributes
    ----------
    lower, upper : ndarray, shape (n_joints,)
        The sampling box, SI (within the joint limits).
    whole_size : int
        Configurations of Ω.
    target_size : int
        Configurations of Ω_t, an independent draw used for validation.
    min_height : float
        Least height of the tool centre and of the joint origins after the
        first above the mounting plane (the base frame's ``z``), m.
    """

    lower: Array
    upper: Array
    whole_size: int = 40000
    target_size: int = 1000
    min_height: float = 0.0

    def __post_init__(self) -> None:
        if not (np.all(np.isfinite(self.lower)) and np.all(np.isfinite(self.upper)) and np.all(self.lower < self.upper)):
            raise ValueError("workspace: joint sampling ranges must be finite with min < max")
        if self.whole_size < 1 or self.target_size < 1:
            raise ValueError("workspace: pool sizes must be positive")

    def sample(self, robot: ForwardModel, count: int, rng: np.random.Generator, name: str, progress: Progress | None = None) -> ConfigurationPool:
        """``count`` kept configurations by rejection, in batches.

        Raises
        ------
        ValueError
            If fewer than 1 in 1,000 draws is kept (limits or height unreachable).
        """
        parts: list[Array] = []
        kept = 0
        drawn = 0
        while kept < count:
            batch = min(max(2 * (count - kept), 256), 100_000)
            q = rng.uniform(self.lower, self.upper, size=(batch, self.lower.size))
            ok = np.concatenate(_in_parts(batch, partial(self._kept, robot, q)))
            parts.append(q[ok])
            kept += int(np.count_nonzero(ok))
            drawn += batch
            if progress is not None:
                progress(min(kept, count), count)
            if drawn >= 1000 * count and kept < count:
                raise InputError(f"workspace: only {kept} of {drawn} joint-box draws are within the joint limits and {self.min_height * 1e3:g} mm above the mounting plane; widen [workspace] joint_ranges_deg or lower min_height_mm")
        q = np.concatenate(parts)[:count]
        poses = _in_parts(count, partial(self._pose, robot, q))
        position, angles = np.concatenate([p for p, _ in poses]), np.concatenate([a for _, a in poses])
        return ConfigurationPool(name, q, position, angles, np.zeros(count, dtype=np.int_), 0)

    def _kept(self, robot: ForwardModel, q: Array, part: slice) -> NDArray[np.bool_]:
        """Which configurations ``q[part]`` (K, n) are assembled and above ``min_height`` (K,)."""
        q = q[part]
        result = robot.forward(q)
        return np.asarray(result.valid & (self._lowest_height(robot, q, result) >= self.min_height))

    @staticmethod
    def _pose(robot: ForwardModel, q: Array, part: slice) -> tuple[Array, Array]:
        """The tool position (K, 3), m, and orientation ``(α, β, γ)`` (K, 3), rad, of ``q[part]`` (K, n)."""
        result = robot.forward(q[part])
        if result.rotation is None:
            raise TypeError("workspace: joint-box sampling needs a forward model that reports the tool orientation")
        alpha, beta, gamma = euler_xyz_angles(result.rotation)
        return result.position, np.column_stack([alpha, beta, gamma])

    @staticmethod
    def _lowest_height(robot: ForwardModel, q: Array, result: ForwardResult) -> Array:
        """Least height (N,) above the mounting plane of the tool centre and the joint origins after the first, m.

        ``result`` is ``robot.forward(q)``; its ``joint_origins`` where it has them
        (serial chains: one evaluation of the chain), else ``robot.joint_origins(q)``.
        """
        height = result.position[:, 2]  # base frame: z is the normal of the mounting plane (floor, wall or ceiling)
        origins = result.joint_origins
        if origins is None:
            evaluate = getattr(robot, "joint_origins", None)
            origins = None if evaluate is None else evaluate(q)
        if origins is not None:  # every link above the plane, not only the tool (the first joint sits on it)
            height = np.minimum(height, np.min(origins[:, 1:, 2], axis=1, initial=np.inf))
        return height

    def contains(self, robot: ForwardModel, q: Array) -> NDArray[np.bool_]:
        """Which configurations ``q`` (N, n_joints) SI :meth:`sample` could keep, (N,).

        Inside the sampling box and ``min_height`` above the mounting plane (tool
        centre and joint origins after the first), at nominal parameters; the
        joint limits are the robot's ``forward(q).valid``, not checked here.
        """
        q = np.asarray(q, dtype=float)
        inside = np.all((q >= self.lower) & (q <= self.upper), axis=1)
        return inside & (self._lowest_height(robot, q, robot.forward(q)) >= self.min_height)

    def pools(
        self, robot: ForwardModel, pool_size: int | None, rng: np.random.Generator, progress: Progress | None = None
    ) -> tuple[ConfigurationPool, ConfigurationPool]:
        """Ω (``pool_size`` configurations, default ``whole_size``) and Ω_t, from one generator."""
        whole = self.sample(robot, self.whole_size if pool_size is None else pool_size, rng, "whole", progress)
        return whole, self.sample(robot, self.target_size, rng, "target")


def pool_generator(seed: int) -> np.random.Generator:
    """The generator Ω and Ω_t are drawn from for ``seed``.

    The first child of ``SeedSequence(seed)``: the ``pools`` stream of both
    studies (``reproduce``, MedRUE and arm) and the pool of ``identifiability``
    and ``select``, so one seed and pool size give one Ω — and one identifiability
    analysis, eliminated parameters in one order — everywhere.
    """
    return np.random.default_rng(np.random.SeedSequence(seed).spawn(1)[0])


def make_pools(
    robot: object, pool_size: int | None, rng: np.random.Generator, progress: Progress | None = None
) -> tuple[ConfigurationPool, ConfigurationPool]:
    """Ω (``pool_size`` configurations, or the robot's workspace data) and Ω_t, from one generator.

    Raises
    ------
    TypeError
        For a robot without a workspace sampler (one not on the generic core).
    """
    from wrenchcal.robots.base import GravityRobot

    if not isinstance(robot, GravityRobot):
        raise TypeError(f"{getattr(robot, 'name', robot)!r}: no workspace sampler to draw pools from")
    return robot.workspace.pools(robot, pool_size, rng, progress)
