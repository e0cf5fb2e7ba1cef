"""The in-memory face representation: an indexed collection of closed level curves.

Pure numpy. See docs/method.md section 1: level `k` has start point `start[k]`, length
`length[k]` and unit velocity samples `velocity[k]` (a point of the closed-curve
space C). The nose tip is the origin of the canonical frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from facegeo.core.errors import GeometryError


@dataclass
class Face:
    """A face as `K` closed level curves of `N` samples each, in the canonical frame.

    Parameters
    ----------
    levels : (K,) float, mm
        Levels `lambda_k = k L / K` of the surface distance from the nose tip.
    start : (K, 3) float, mm
        Start point `p_k` of each curve (on the symmetry plane, forehead side).
    velocity : (K, N, 3) float
        Unit velocity samples `v_k(s_i)`, projected onto C.
    length : (K,) float, mm
        Curve lengths `l_k`.
    points : (K, N, 3) float, mm, optional
        The resampled curve points (for display; derivable from the other three).
    attrs : dict
        Metadata (scan id, subject, expression, provenance, parameters); JSON-serialisable.
    valid : (K,) bool, optional
        Which levels the scan really has (default: all). A missing level (``False``: beyond
        where the scan's curves break, e.g. at an unfillable hole or where the scan is cut
        short) still holds finite placeholder arrays, so vectorised code never sees NaN:
        by convention (`fill_missing`) a copy of the nearest valid level below it (or, when
        no level below is valid, the nearest valid level above it). Distances, geodesics
        and means should use only the levels valid in every face involved.
    sample_valid : (K, N) bool, optional
        Which samples of each level the scan really has (default: all; docs/method.md section
        7). A partial level (``valid[k]`` True, some ``sample_valid[k]`` False) is a level set
        that ended on the mesh boundary in open arcs: its gaps are bridged
        (`facegeo.curves.levels`) so that the curve is closed, and the bridge's samples are
        invalid; sample ``i`` stands for the velocity ``v_i`` of the edge from sample ``i``
        to ``i + 1``. Distances weigh invalid samples (in either face) by 0 and renormalise
        (`facegeo.geometry.face_space`). Entries at missing levels mean nothing.
    """

    levels: np.ndarray
    start: np.ndarray
    velocity: np.ndarray
    length: np.ndarray
    points: np.ndarray | None = None
    attrs: dict[str, Any] = field(default_factory=dict)
    valid: np.ndarray | None = None
    sample_valid: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.levels = np.asarray(self.levels, dtype=np.float64)
        self.start = np.asarray(self.start, dtype=np.float64)
        self.velocity = np.asarray(self.velocity, dtype=np.float64)
        self.length = np.asarray(self.length, dtype=np.float64)
        if self.velocity.ndim != 3 or self.velocity.shape[2] != 3:
            raise GeometryError(f"velocity must have shape (K, N, 3), got {self.velocity.shape}")
        k = self.velocity.shape[0]
        for name, arr, shape in (("levels", self.levels, (k,)), ("start", self.start, (k, 3)),
                                 ("length", self.length, (k,))):
            if arr.shape != shape:
                raise GeometryError(f"{name} must have shape {shape}, got {arr.shape}")
        if self.points is not None:
            self.points = np.asarray(self.points, dtype=np.float64)
            if self.points.shape != self.velocity.shape:
                raise GeometryError(
                    f"points must have shape {self.velocity.shape}, got {self.points.shape}")
        if self.valid is None:
            self.valid = np.ones(k, dtype=bool)
        else:
            valid = np.asarray(self.valid)
            if valid.shape != (k,):
                raise GeometryError(f"valid must have shape {(k,)}, got {valid.shape}")
            if valid.dtype != bool:
                if not np.all(np.isin(valid, (0, 1))):
                    raise GeometryError("valid must hold booleans (or 0/1)")
            self.valid = valid.astype(bool)
        if self.sample_valid is not None:
            mask = np.asarray(self.sample_valid)
            if mask.shape != self.velocity.shape[:2]:
                raise GeometryError(f"sample_valid must have shape {self.velocity.shape[:2]}, "
                                    f"got {mask.shape}")
            if mask.dtype != bool and not np.all(np.isin(mask, (0, 1))):
                raise GeometryError("sample_valid must hold booleans (or 0/1)")
            self.sample_valid = mask.astype(bool)

    @property
    def n_valid(self) -> int:
        """Number of valid (present) levels."""
        return int(np.count_nonzero(self.valid))

    @property
    def all_valid(self) -> bool:
        """True when every level is present."""
        return bool(np.all(self.valid))

    def sample_mask(self) -> np.ndarray:
        """(K, N) bool: the samples the scan has (all True without `sample_valid`; every
        sample of a missing level False)."""
        mask = (np.ones(self.velocity.shape[:2], dtype=bool) if self.sample_valid is None
                else self.sample_valid.copy())
        mask[~np.asarray(self.valid, dtype=bool)] = False
        return mask

    @property
    def partial_levels(self) -> np.ndarray:
        """(K,) bool: valid levels with some invalid (bridged) samples."""
        if self.sample_valid is None:
            return np.zeros(self.n_levels, dtype=bool)
        return np.asarray(self.valid, dtype=bool) & ~self.sample_valid.all(axis=1)

    @property
    def n_levels(self) -> int:
        return self.velocity.shape[0]

    @property
    def n_samples(self) -> int:
        return self.velocity.shape[1]

    @property
    def max_level(self) -> float:
        """`L`, the largest level, mm."""
        return float(self.levels[-1])

    def curve_points(self) -> np.ndarray:
        """Reconstruct the curves, (K, N, 3) mm: `c(s_i) = p + (l / N) sum_{j<i} v_j`."""
        n = self.n_samples
        steps = self.velocity * (self.length[:, None, None] / n)
        cumulative = np.concatenate([np.zeros_like(steps[:, :1]), np.cumsum(steps, axis=1)[:, :-1]],
                                    axis=1)
        return self.start[:, None, :] + cumulative


def fill_missing(valid: np.ndarray, *arrays: np.ndarray) -> tuple[np.ndarray, ...]:
    """Placeholder values for missing levels: copy the nearest valid level below.

    Levels before the first valid one copy the first valid level. The copies are finite
    and (for velocities) points of C, so vectorised code over all K levels stays finite;
    their values mean nothing and must be masked out with `valid`.

    Parameters
    ----------
    valid : (K,) bool
        At least one True.
    *arrays : (K, ...) arrays
        Per-level arrays (e.g. ``start (K, 3)``, ``velocity (K, N, 3)``, ``length (K,)``);
        the entries at missing levels are ignored (they may be NaN).

    Returns
    -------
    tuple of (K, ...) arrays
        New arrays with the missing levels replaced.
    """
    valid = np.asarray(valid, dtype=bool)
    if not valid.any():
        raise GeometryError("fill_missing: no valid level to copy from")
    k = valid.shape[0]
    idx = np.where(valid, np.arange(k), -1)
    idx = np.maximum.accumulate(idx)
    idx[idx < 0] = int(np.flatnonzero(valid)[0])
    out = []
    for arr in arrays:
        arr = np.asarray(arr)
        if arr.shape[:1] != (k,):
            raise GeometryError(f"fill_missing: array of shape {arr.shape} does not have K = {k}")
        out.append(arr[idx].copy())
    return tuple(out)
