"""Exact where it decides: refine a matrix of lower bounds of a distance only at the pairs
whose recognition decision could change (docs/method.md sections 4 and 6).

Given ``bound <= exact`` for every pair (`facegeo.geometry.bounds`) and a function that
computes exact distances for a list of pairs, `refine_distances` returns a matrix ``D`` that
holds the exact distance where a pair was refined and the bound elsewhere, such that the
protocols of `facegeo.eval.recognition` read the same numbers from ``D`` as from the exact
matrix:

- **Identification** (gallery and probes as `facegeo.eval.recognition.identification`
  chooses them): a probe's rank is ``1 + #{j != g : d_j <= d_g}``. The genuine pair is
  refined first; then, branch and bound, every gallery entry whose bound is ``<= tau`` is
  refined, with ``tau = d_g`` (or, when the CMC is wanted only up to rank ``R``,
  ``min(d_g, R-th smallest refined distance)``; ``R = 1`` is the exact nearest neighbour:
  refine in bound order until the best exact distance is below every unrefined bound). An
  unrefined entry has ``exact >= bound > tau``, so it is behind the genuine entry in ``D``
  and in the exact matrix alike: every probe's rank (up to ``R``) is exact, hence rank-1,
  rank-1 per expression and the CMC. This part uses only ``bound <= exact``.
- **Verification**: a reported rate (EER, VR at the target FAR, and both with rejected scans
  counted as misses) is read off two consecutive ROC points, at thresholds ``L < U``
  (``L = -inf`` for the first point, ``U = +inf`` for the closing point ``(1, 1)`` of the ROC
  with rejections). Every pair whose bound lies in ``[L / r, U]`` is refined, with ``r`` the
  largest ``exact / bound`` seen on the refined pairs times a safety factor; this repeats on
  the new ``D`` until no pair is added. Then an unrefined pair has ``bound > U`` (so
  ``exact > U``) or ``bound < L / r`` (so ``exact < L``, as long as no unrefined pair's
  ``exact / bound`` exceeds ``r``): the pairs with distances in ``[L, U]`` and their values
  are the same in both matrices, and so are the counts below ``L``, hence the two ROC points
  and the rate. This part rests on the ratio: on facial curves the geodesic is at most about
  0.13% longer than the pointwise bound, and the start and length parts are exact in it.

Pure numpy and pandas: the exact distance comes in as a function.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from facegeo.core.errors import RecognitionError
from facegeo.eval.recognition import (_check_matrix, _check_scans, choose_gallery,
                                      pair_labels, roc_curve)

__all__ = ["REASONS", "RefinedDistances", "operating_brackets", "refine_distances"]

#: Bits of `RefinedDistances.reason`: why a pair was refined.
REASONS = {"identification": 1, "verification": 2}

#: Default safety factor on the largest exact / bound ratio seen.
DEFAULT_SAFETY = 1.01


@dataclass
class RefinedDistances:
    """The result of `refine_distances`.

    Attributes
    ----------
    distances : (n, n) float
        Exact where `refined`, the bound elsewhere; symmetric, zero diagonal.
    refined : (n, n) bool
        Symmetric; False on the diagonal.
    reason : (n, n) uint8
        Bits of `REASONS` (0 where not refined).
    ratio : float
        Largest ``exact / bound`` over the refined pairs (1 when none had a positive bound).
    band_ratio : float
        ``max(ratio, 1) * safety``: the ``r`` of the verification bands.
    rounds : int
        Calls of the exact function.
    brackets : list of (str, float, float)
        The operating points' ROC thresholds ``(name, L, U)`` at the end.
    """

    distances: np.ndarray
    refined: np.ndarray
    reason: np.ndarray
    ratio: float
    band_ratio: float
    rounds: int
    brackets: list = field(default_factory=list)

    def pairs(self) -> np.ndarray:
        """The refined pairs ``i < j``, (P, 2) int, in row-major order."""
        i, j = np.nonzero(np.triu(self.refined, k=1))
        return np.stack([i, j], axis=1).astype(np.int64)

    def counts(self) -> dict[str, int]:
        """Refined pairs: in all, of all pairs, and per reason (a pair may have both)."""
        upper = np.triu(self.reason, k=1)
        n = self.distances.shape[0]
        out = {"pairs": int(n * (n - 1) // 2), "refined": int(np.count_nonzero(upper))}
        for name, bit in REASONS.items():
            out[name] = int(np.count_nonzero(upper & bit))
        return out


def _roc_points(d: np.ndarray, subjects) -> tuple[pd.DataFrame, int, int]:
    scores, genuine = pair_labels(d, subjects)
    return roc_curve(scores, genuine), int(genuine.sum()), int((~genuine).sum())


def operating_brackets(distances: np.ndarray, subjects, far_target: float = 0.001,
                       totals: tuple[int, int] | None = None) -> list[tuple[str, float, float]]:
    """The ROC thresholds each reported verification rate is read between.

    Follows `facegeo.eval.recognition.equal_error_rate` and `vr_at_far` point for point: each
    reads two consecutive points ``k - 1, k`` of the ROC polyline, whose thresholds are
    returned (``-inf`` for the first point; ``+inf`` for the closing point ``(1, 1)`` of the
    ROC with rejected scans).

    Parameters
    ----------
    distances : (n, n) float
    subjects : (n,) str
    far_target : float
    totals : (n_genuine_all, n_impostor_all), optional
        Pairs of all scans, rejected ones included: adds the rates with rejected scans counted
        as misses (`facegeo.eval.recognition.rates_with_rejections`).

    Returns
    -------
    list of (name, L, U)
    """
    roc, n_gen, n_imp = _roc_points(distances, subjects)
    thr = roc["threshold"].to_numpy()
    far = roc["far"].to_numpy()
    vr = roc["vr"].to_numpy()
    curves = [("", far, vr, thr)]
    if totals is not None:
        g_all, i_all = int(totals[0]), int(totals[1])
        curves.append(("_rejected_as_misses",
                       np.r_[far * (n_imp / i_all if i_all else 0.0), 1.0],
                       np.r_[vr * (n_gen / g_all if g_all else 0.0), 1.0],
                       np.r_[thr, np.inf]))
    out = []
    for suffix, f_, v_, t_ in curves:
        f = f_ - (1.0 - v_)
        k = int(np.argmax(f >= 0))
        out.append((f"eer{suffix}", float(t_[max(k - 1, 0)]), float(t_[k])))
        k = int(np.searchsorted(f_, far_target, side="right"))
        if k < len(f_):
            out.append((f"vr_at_far{suffix}", float(t_[k - 1]), float(t_[k])))
    return out


def refine_distances(bound: np.ndarray, exact: Callable[[np.ndarray], np.ndarray],
                     scans: pd.DataFrame, *, gallery_expression: str = "neutral",
                     far_target: float = 0.001, totals: tuple[int, int] | None = None,
                     cmc_rank: int | None = None, safety: float = DEFAULT_SAFETY,
                     identify: bool = True, verify: bool = True,
                     transforms: Mapping[str, Callable[[np.ndarray], np.ndarray]] | None = None,
                     max_rounds: int = 1000) -> RefinedDistances:
    """Refine a matrix of lower bounds where a recognition decision could change.

    Parameters
    ----------
    bound : (n, n) float
        Lower bounds of the distance between all scans (symmetric, zero diagonal), in the
        order of `scans`.
    exact : callable
        ``exact(pairs)`` with pairs (P, 2) int (``i < j``) returns their exact distances
        (P,) float.
    scans : DataFrame
        ``scan_id``, ``subject``, ``expression`` (the accepted scans, matrix order).
    gallery_expression : str
        As in `facegeo.eval.recognition.identification`.
    far_target : float
        As in `facegeo.eval.recognition.verification`.
    totals : (n_genuine_all, n_impostor_all), optional
        Also keep the rates with rejected scans counted as misses (`operating_brackets`).
    cmc_rank : int, optional
        Exact ranks up to this rank only (default: every rank, the whole CMC).
    safety : float
        Factor (>= 1) on the largest ``exact / bound`` seen, for the verification bands.
    identify, verify : bool
        Keep the identification, the verification rates.
    transforms : dict, optional
        Scores recognition reads besides the distance itself, each a function of the (n, n)
        matrix that is entrywise and non-decreasing in each entry (a fusion such as
        ``w (d - mean) / std + other``, `facegeo.eval.recognition.fuse`): the decisions of
        each are kept too, with ``f(bound)`` and ``f(r bound)`` bounding ``f(exact)``.
    max_rounds : int
        Most calls of `exact` (a guard; each call adds pairs, so the loop ends by itself).

    Returns
    -------
    RefinedDistances

    Raises
    ------
    RecognitionError
        Bad inputs, or an "exact" distance below its bound (the bound is not one).
    """
    b = _check_matrix(bound, "bounds")
    n = b.shape[0]
    scans = _check_scans(scans, n)
    if not (np.isfinite(safety) and safety >= 1.0):
        raise RecognitionError(f"refine: safety must be a finite number >= 1, got {safety}")
    if cmc_rank is not None and int(cmc_rank) < 1:
        raise RecognitionError(f"refine: cmc_rank must be >= 1, got {cmc_rank}")
    if (b < 0).any() or np.abs(np.diag(b)).max(initial=0.0) > 0:
        raise RecognitionError("refine: bounds must be >= 0 with a zero diagonal")
    if not np.array_equal(b, b.T):
        raise RecognitionError("refine: the matrix of bounds must be symmetric")
    d = b.copy()
    refined = np.zeros((n, n), dtype=bool)
    reason = np.zeros((n, n), dtype=np.uint8)
    state: dict[str, Any] = {"ratio": 1.0, "rounds": 0}

    def run(i: np.ndarray, j: np.ndarray, why: int) -> int:
        """Refine the pairs (i, j) not refined yet; the number refined."""
        lo, hi = np.minimum(i, j), np.maximum(i, j)
        keep = lo != hi
        keys = np.unique(lo[keep] * n + hi[keep])
        lo, hi = keys // n, keys % n
        new = ~refined[lo, hi]
        reason[lo, hi] |= why
        reason[hi, lo] |= why
        lo, hi = lo[new], hi[new]
        if len(lo) == 0:
            return 0
        if state["rounds"] >= max_rounds:
            raise RecognitionError(f"refine: still refining after {max_rounds} rounds")
        state["rounds"] += 1
        vals = np.asarray(exact(np.stack([lo, hi], axis=1)), dtype=np.float64).ravel()
        if vals.shape != lo.shape or not np.isfinite(vals).all():
            raise RecognitionError(f"refine: the exact function returned {vals.shape} values "
                                   f"(finite: {bool(np.isfinite(vals).all())}) for "
                                   f"{len(lo)} pairs")
        lb = b[lo, hi]
        below = vals < lb
        if below.any():
            q = int(np.flatnonzero(below)[0])
            raise RecognitionError(f"refine: exact distance {vals[q]!r} of pair "
                                   f"({int(lo[q])}, {int(hi[q])}) is below its bound "
                                   f"{lb[q]!r}: the bound is not a lower bound")
        pos = lb > 0
        if pos.any():
            state["ratio"] = max(state["ratio"], float((vals[pos] / lb[pos]).max()))
        d[lo, hi] = vals
        d[hi, lo] = vals
        refined[lo, hi] = True
        refined[hi, lo] = True
        return len(lo)

    scores: dict[str, Callable[[np.ndarray], np.ndarray]] = {"distance": lambda m: m}
    for name, fn in (transforms or {}).items():
        if name in scores or not callable(fn):
            raise RecognitionError(f"refine: transform {name!r} must be a new name and callable")
        scores[name] = fn
    low = {name: np.asarray(fn(b), dtype=np.float64) for name, fn in scores.items()}

    if identify:
        gallery = choose_gallery(scans, gallery_expression)
        gpos = gallery.to_numpy()
        col = {s: k for k, s in enumerate(gallery.index.astype(str))}
        subj = scans["subject"].to_numpy()
        is_gallery = np.zeros(n, dtype=bool)
        is_gallery[gpos] = True
        probes = np.flatnonzero(~is_gallery & scans["subject"].isin(col).to_numpy())
        genuine = np.array([col[s] for s in subj[probes]], dtype=np.int64)
        n_gal = len(gpos)
        rank_cap = n_gal if cmc_rank is None else min(int(cmc_rank), n_gal)
        run(probes, gpos[genuine], REASONS["identification"])
        while len(probes):
            added = 0
            for name, fn in scores.items():
                rows = np.asarray(fn(d), dtype=np.float64)[np.ix_(probes, gpos)]
                tau = rows[np.arange(len(probes)), genuine]
                if rank_cap < n_gal:
                    vals = np.where(refined[np.ix_(probes, gpos)], rows, np.inf)
                    kth = np.partition(vals, rank_cap - 1, axis=1)[:, rank_cap - 1]
                    tau = np.minimum(tau, kth)
                cand = (~refined[np.ix_(probes, gpos)]
                        & (low[name][np.ix_(probes, gpos)] <= tau[:, None]))
                pr, gc = np.nonzero(cand)
                added += run(probes[pr], gpos[gc], REASONS["identification"])
            if added == 0:
                break

    brackets: list = []
    if verify:
        subjects = scans["subject"].to_numpy()
        iu, ju = np.triu_indices(n, k=1)
        while True:
            r = max(state["ratio"], 1.0) * float(safety)
            sel = np.zeros(len(iu), dtype=bool)
            brackets = []
            for name, fn in scores.items():
                found = operating_brackets(np.asarray(fn(d), dtype=np.float64), subjects,
                                           far_target, totals)
                lo_s = low[name][iu, ju]
                hi_s = np.asarray(fn(b * r), dtype=np.float64)[iu, ju]
                for rate, lo_t, hi_t in found:
                    sel |= (lo_s <= hi_t) & (hi_s >= lo_t)
                    brackets.append((rate if name == "distance" else f"{name}:{rate}",
                                     lo_t, hi_t))
            sel &= ~refined[iu, ju]
            if run(iu[sel], ju[sel], REASONS["verification"]) == 0:
                break
    return RefinedDistances(d, refined, reason, float(state["ratio"]),
                            max(float(state["ratio"]), 1.0) * float(safety),
                            int(state["rounds"]), brackets)
