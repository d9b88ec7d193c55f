"""Calibration plans: the chosen configurations in an order that keeps joint travel short.

The move time between two configurations is that of the slowest joint,
``max_j |Δq_j| / v_j`` with the joint speeds ``v_j`` of the robot's workspace data
(``[motion]``), so a plan that is short in this metric is quick to run. The order
is a nearest-neighbour tour started at the configuration nearest the middle of
the joint ranges, improved by 2-opt until no reversal shortens it (an open path:
the robot does not return to the start, and 2-opt may move the start).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def move_times(q: Array, speeds: Array) -> Array:
    """Pairwise move times (n, n), s, for joints ``q`` (n, n_joints) SI and speeds (n_joints,) SI/s."""
    q = np.asarray(q, dtype=float)
    return np.max(np.abs(q[:, None, :] - q[None, :, :]) / speeds, axis=2)


def consecutive_move_times(q: Array, speeds: Array) -> Array:
    """Move times (n − 1,), s, from each configuration of ``q`` (n, n_joints) to the next: O(n) memory.

    Equal to ``move_times(q, speeds)[k, k + 1]``, without the (n, n) table.
    """
    q = np.asarray(q, dtype=float)
    return np.max(np.abs(np.diff(q, axis=0)) / speeds, axis=1) if len(q) > 1 else np.zeros(0)


def path_length(order: NDArray[np.intp], times: Array) -> float:
    """Total move time of visiting ``order``, s."""
    return float(np.sum(times[order[:-1], order[1:]]))


def order_configurations(q: Array, speeds: Array, start: int | None = None, max_passes: int = 100) -> NDArray[np.intp]:
    """A short visiting order of ``q`` (n, n_joints): nearest neighbour, then 2-opt.

    Parameters
    ----------
    q : ndarray, shape (n, n_joints)
    speeds : ndarray, shape (n_joints,)
        Joint speeds, m/s or rad/s.
    start : int, optional
        Start of the nearest-neighbour tour (2-opt may then move it); default the
        configuration nearest the centre of ``q``'s range.
    max_passes : int
        Cap on 2-opt passes.

    Returns
    -------
    ndarray of int, shape (n,)
        A permutation of ``range(n)``.
    """
    times = move_times(q, np.asarray(speeds, dtype=float))
    n = len(times)
    if n <= 2:
        return np.arange(n)
    if start is None:
        centre = (q.min(axis=0) + q.max(axis=0)) / 2
        start = int(np.argmin(np.max(np.abs(q - centre) / speeds, axis=1)))
    order = [start]
    left = set(range(n)) - {start}
    while left:
        here = order[-1]
        nxt = min(left, key=lambda k: (times[here, k], k))
        order.append(nxt)
        left.remove(nxt)
    path = np.array(order, dtype=np.intp)
    for _ in range(max_passes):
        improved = False
        for i in range(0, n - 1):
            b = path[i]
            # reversing path[i:j+1] replaces edges (a,b) and (c,d) by (a,c) and (b,d);
            # at i = 0 there is no a, at the end no d (the path is open at both ends)
            c = path[i + 1 :]
            d = np.append(path[i + 2 :], -1)
            has_d = d >= 0
            d_safe = np.maximum(d, 0)
            gain = np.where(has_d, times[c, d_safe] - times[b, d_safe], 0.0)
            if i > 0:
                a = path[i - 1]
                gain = gain + times[a, b] - times[a, c]
            j = int(np.argmax(gain))
            if gain[j] > 1e-12:
                path[i : i + j + 2] = path[i : i + j + 2][::-1]
                improved = True
        if not improved:
            break
    return path
