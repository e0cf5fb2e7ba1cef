"""The in-memory face representation: an indexed collection of closed level curves.

Pure numpy. See method.md section 1: level `k` has start point `start[k]`, length
`length[k]` and unit velocity samples `velocity[k]` (a point of the closed-curve
space C). The nose tip is the origin of the canonical frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from facegeo.errors import GeometryError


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
    """

    levels: np.ndarray
    start: np.ndarray
    velocity: np.ndarray
    length: np.ndarray
    points: np.ndarray | None = None
    attrs: dict[str, Any] = field(default_factory=dict)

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
