"""Navigation metrics as pure functions over batched tensors (habitat-lab ``nav.py`` definitions).

- Success: STOP was called and the geodesic distance to the goal is below ``success_distance``.
  Ending near the goal without calling STOP is not success.
- SPL (Anderson et al. 2018): ``S * l / max(l, p)``, with ``l`` the geodesic distance from the
  start to the goal and ``p`` the length of the agent's path (sum of Euclidean step lengths).
- SoftSPL: ``max(0, 1 - d_T / l) * l / max(l, p)``, i.e. SPL with success replaced by progress.
- Coverage (exploration): the tiles, swept cells, seen floor, rooms and categories of
  :data:`COVERAGE_METRICS`, defined (and tracked per step) in :mod:`crl_bench.envs.coverage`.

Instruction following (VLN-CE, ``habitat_extensions/measures.py``; Ilharco et al. 2019, "General
Evaluation for Instruction Conditioned Navigation using Dynamic Time Warping"):

- DTW(Q, R): the dynamic time warping distance between the agent's path ``Q`` (its positions,
  repeats dropped: VLN-CE appends a position only when it differs from the last) and the reference
  path ``R``, with Euclidean point distances:
  ``D[i, j] = |q_i - r_j| + min(D[i-1, j], D[i, j-1], D[i-1, j-1])``, ``D[0, 0] = |q_0 - r_0|``,
  ``DTW = D[|Q|-1, |R|-1]``. Exact DTW (VLN-CE defaults to ``fastdtw``, an approximation of it).
- nDTW = ``exp(-DTW(Q, R) / (|R| * d_th))`` with ``d_th`` the success distance (3.0 m in VLN-CE).
- SDTW = ``Success * nDTW``.
- Oracle success: the agent came within the success distance of the goal at some point of its path.
"""

from __future__ import annotations

import math

import numpy as np
import torch

GOAL_METRICS = ("success", "spl", "softspl", "distance_to_goal")
"""The metrics of a goal task (habitat's measures), in table order."""
INSTRUCTION_METRICS = ("success", "spl", "ndtw", "sdtw", "oracle_success", "path_length", "distance_to_goal")
"""The metrics of instruction following (VLN-CE's measures), in table order."""
COVERAGE_METRICS = ("endpoint_tiles", "swept_cells_1m", "swept_cells_0p5m", "swept_share_1m", "seen_area",
                    "seen_share", "rooms_entered", "rooms_share", "categories_seen")
"""The coverage metrics of every navigation env, in table order (defined in :mod:`crl_bench.envs.coverage`):
the CRL authors' endpoint tiles, floor cells swept at 1 m and 0.5 m (and the 1 m share of the house),
seen floor (m², share: Active Neural SLAM's coverage), rooms entered (count, share), object
categories seen."""
TILE_SIZE = 0.1
"""Side (m) of the endpoint tiles (the CRL authors' rounding of the position to 0.1 m)."""


def success(called_stop: torch.Tensor, distance_to_goal: torch.Tensor, success_distance: float) -> torch.Tensor:
    """Bool tensor: STOP called while strictly closer than ``success_distance``."""
    return called_stop & (distance_to_goal < success_distance)


def spl(is_success: torch.Tensor, start_distance: torch.Tensor, path_length: torch.Tensor) -> torch.Tensor:
    """Success weighted by (normalised inverse) path length."""
    return is_success.float() * start_distance / torch.maximum(start_distance, path_length)


def softspl(distance_to_goal: torch.Tensor, start_distance: torch.Tensor, path_length: torch.Tensor) -> torch.Tensor:
    """SPL with success replaced by the progress ``max(0, 1 - d_T / l)``."""
    progress = torch.clamp(1.0 - distance_to_goal / start_distance, min=0.0)
    return progress * start_distance / torch.maximum(start_distance, path_length)


def tile_index(xy: torch.Tensor, tile_size: float = TILE_SIZE) -> torch.Tensor:
    """Integer tile coordinates (..., 2) of positions, rounding to the nearest ``tile_size``."""
    return torch.round(xy / tile_size).long()


def dtw(path, reference) -> float:
    """Exact DTW distance (module doc) between two paths (K, 2) and (R, 2); the reference
    implementation the batched :func:`dtw_row` is tested against (O(K R) in Python)."""
    q, r = np.asarray(path, dtype=np.float64), np.asarray(reference, dtype=np.float64)
    cost = np.linalg.norm(q[:, None, :] - r[None, :, :], axis=-1)
    d = np.full((len(q) + 1, len(r) + 1), np.inf)
    d[0, 0] = 0.0
    for i in range(1, len(q) + 1):
        for j in range(1, len(r) + 1):
            d[i, j] = cost[i - 1, j - 1] + min(d[i - 1, j], d[i, j - 1], d[i - 1, j - 1])
    return float(d[-1, -1])


def ndtw(dtw_distance, reference_length, success_distance: float):
    """nDTW ``exp(-DTW / (|R| * d_th))`` (works on floats and tensors)."""
    if torch.is_tensor(dtw_distance):
        return torch.exp(-dtw_distance / (reference_length * success_distance))
    return math.exp(-dtw_distance / (reference_length * success_distance))


def sdtw(is_success, ndtw_value):
    """SDTW: nDTW where the episode succeeded, else 0."""
    return is_success.float() * ndtw_value if torch.is_tensor(is_success) else float(is_success) * ndtw_value


def dtw_row(prev_row: torch.Tensor | None, reference: torch.Tensor, position: torch.Tensor) -> torch.Tensor:
    """The next row of the DTW cost matrix of N paths at once: the agent's new position (N, 2)
    against the references (N, R, 2) (padded rows past a reference's end are never read), given the
    previous row (N, R) (None: the position is the path's first).

    Along a row the recurrence ``D[i, j] = c_j + min(A_j, D[i, j-1])`` with
    ``A_j = min(D[i-1, j], D[i-1, j-1])`` unrolls to ``D[i, j] = C_j + min_{k<=j}(A_k - C_{k-1})``
    (``C`` the cumulative sum of the costs ``c``), one cumulative min instead of a loop over ``j``.
    Computed in float64, returned in the previous row's dtype (float32 when new).
    """
    cost = torch.linalg.norm(reference.double() - position.double()[:, None, :], dim=-1)
    inf = torch.full_like(cost[:, :1], float("inf"))
    if prev_row is None:
        above = torch.cat([torch.zeros_like(inf), inf.expand(-1, cost.shape[1] - 1)], dim=1)
        dtype = torch.float32
    else:
        prev = prev_row.double()
        above = torch.minimum(prev, torch.cat([inf, prev[:, :-1]], dim=1))
        dtype = prev_row.dtype
    csum = torch.cumsum(cost, dim=1)
    before = torch.cat([torch.zeros_like(inf), csum[:, :-1]], dim=1)
    return (csum + torch.cummin(above - before, dim=1).values).to(dtype)
