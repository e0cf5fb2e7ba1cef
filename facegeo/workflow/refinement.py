"""The distance stage in ``distance.mode: refine``: lower bounds for every pair, exact
distances only where a recognition decision could change (`facegeo.eval.refine`).

The jobs (workflow/rules/distances.smk), for the paper's and the fitted metric alike:

1. `bound_matrices`, one job: the pointwise-angle bound of ``d_H`` (and its parts) for all
   pairs of accepted scans (`facegeo.geometry.bounds`);
2. `plan_pairs`, one job: the pairs the refinement will most likely need, found by running it
   on the bounds with the exact distance guessed as ``bound * safety``; cut into chunks of
   at most ``distance.refine_pairs`` pairs;
3. one job per chunk: the exact distances of its pairs (`facegeo.geometry.face_space.pair_distances`);
4. `gather`, one job: the refinement proper (`facegeo.eval.refine.refine_distances`) with the
   chunks' exact distances, computing itself the few pairs the plan missed (counted in the
   record); writes the matrices as one block over all scans, which the matrix gather turns
   into the usual store and CSV, and the record of the refined pairs.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pandas as pd

from facegeo.core.errors import RecognitionError
from facegeo.eval.recognition import fuse, fusion_rule
from facegeo.eval.refine import DEFAULT_SAFETY, REASONS, refine_distances
from facegeo.geometry import bounds as bd
from facegeo.geometry import face_space as fs
from facegeo.geometry.face import Face

__all__ = ["MODES", "PARTS", "bound_matrices", "chunk_pairs", "exact_parts",
           "fusion_transforms", "gather", "plan_pairs",
           "verification_totals"]

#: ``distance.mode`` values.
MODES = ("exact", "refine")

#: The matrices of a distance block, as `distance_block` writes them.
PARTS = ("total", "start", "velocity", "length")


def bound_matrices(faces: Sequence[Face], weights, params=None, workers: int = 1
                   ) -> dict[str, np.ndarray]:
    """The angle bound of ``d_H`` between all `faces` and its parts, (n, n) each, with
    ``levels_used`` (levels valid in both faces) as `pairwise_distances` gives it."""
    inp = bd._faces_inputs(faces, weights, params)
    out = bd.angle_bound_parts(inp, workers=workers)
    valid = inp.valid.astype(np.int64)
    out["levels_used"] = valid @ valid.T
    return out


def verification_totals(all_scans: pd.DataFrame) -> tuple[int, int]:
    """Genuine and impostor pairs over every scan, rejected ones included (as
    `facegeo.eval.recognition.rates_with_rejections` counts them)."""
    sizes = all_scans["subject"].astype(str).value_counts().to_numpy()
    n = len(all_scans)
    g = int((sizes * (sizes - 1) // 2).sum())
    return g, int(n * (n - 1) // 2 - g)


def plan_pairs(bound: np.ndarray, scans: pd.DataFrame, all_scans: pd.DataFrame, *,
               gallery_expression: str, far_target: float,
               safety: float = DEFAULT_SAFETY, transforms=None) -> np.ndarray:
    """The pairs ``i < j`` (P, 2) the refinement of `bound` will most likely refine: it run
    with every exact distance guessed as ``bound * safety``."""
    b = np.asarray(bound, dtype=np.float64)

    def guess(pairs):
        return b[pairs[:, 0], pairs[:, 1]] * safety

    res = refine_distances(b, guess, scans, gallery_expression=gallery_expression,
                           far_target=far_target, totals=verification_totals(all_scans),
                           safety=safety * safety, transforms=transforms)
    return res.pairs()


def chunk_pairs(n_pairs: int, size: int) -> int:
    """Chunks of at most `size` pairs for `n_pairs` pairs (at least one, maybe empty)."""
    return max(1, -(-int(n_pairs) // int(size)))


def gather(bounds: dict[str, np.ndarray], scans: pd.DataFrame, all_scans: pd.DataFrame,
           computed: dict[str, np.ndarray], compute: Callable[[np.ndarray], dict], *,
           gallery_expression: str, far_target: float, safety: float = DEFAULT_SAFETY,
           transforms=None) -> tuple[dict[str, np.ndarray], pd.DataFrame, dict[str, Any]]:
    """Refine the bound matrices with the exact distances of the planned pairs.

    Parameters
    ----------
    bounds : dict of (n, n) float
        `bound_matrices` of the accepted scans (in the order of `scans`).
    scans, all_scans : DataFrame
        The accepted scans; every scan (for the rates with rejected scans as misses).
    computed : dict
        ``pairs`` (P, 2) and one (P,) array per name of `PARTS`: the chunks' exact distances.
    compute : callable
        ``compute(pairs)`` -> dict of `PARTS` arrays: exact distances of pairs the plan missed.
    gallery_expression, far_target, safety, transforms
        As in `facegeo.eval.refine.refine_distances` (`fusion_transforms`).

    Returns
    -------
    matrices : dict of (n, n) float
        `PARTS` and ``levels_used``: exact where refined, the bounds elsewhere.
    refined : DataFrame
        ``scan_a, scan_b, identification, verification`` (reasons), one row per refined pair.
    record : dict
        Counts (pairs, refined, per reason, planned, computed in the gather), the ratio and
        band ratio, the rounds, the brackets.
    """
    n = len(scans)
    pairs = np.asarray(computed["pairs"], dtype=np.int64).reshape(-1, 2)
    key = {int(i) * n + int(j): q for q, (i, j) in enumerate(pairs)}
    extra: dict[int, dict[str, float]] = {}

    def exact(want: np.ndarray) -> np.ndarray:
        keys = want[:, 0] * n + want[:, 1]
        missing = np.array([k for k in keys.tolist() if k not in key and k not in extra],
                           dtype=np.int64)
        if len(missing):
            got = compute(np.stack([missing // n, missing % n], axis=1))
            for q, k in enumerate(missing.tolist()):
                extra[k] = {p: float(got[p][q]) for p in PARTS}
        return np.array([computed["total"][key[k]] if k in key else extra[k]["total"]
                         for k in keys.tolist()])

    res = refine_distances(bounds["total"], exact, scans, gallery_expression=gallery_expression,
                           far_target=far_target, totals=verification_totals(all_scans),
                           safety=safety, transforms=transforms)
    out = {p: np.array(bounds[p], dtype=np.float64, copy=True) for p in PARTS}
    out["levels_used"] = np.asarray(bounds["levels_used"], dtype=np.float64).copy()
    done = res.pairs()
    for p in PARTS:
        vals = np.array([computed[p][key[k]] if k in key else extra[k][p]
                         for k in (done[:, 0] * n + done[:, 1]).tolist()])
        if len(done):
            out[p][done[:, 0], done[:, 1]] = vals
            out[p][done[:, 1], done[:, 0]] = vals
    ids = scans["scan_id"].astype(str).to_numpy()
    why = res.reason[done[:, 0], done[:, 1]] if len(done) else np.zeros(0, np.uint8)
    table = pd.DataFrame({"scan_a": ids[done[:, 0]], "scan_b": ids[done[:, 1]],
                          **{name: (why & bit) > 0 for name, bit in REASONS.items()}})
    planned = set(key)
    record = {**res.counts(), "planned": int(len(pairs)),
              "planned_unused": int(len(planned - set((done[:, 0] * n + done[:, 1]).tolist()))),
              "computed_in_gather": int(len(extra)), "ratio": res.ratio,
              "band_ratio": res.band_ratio, "safety": float(safety), "rounds": res.rounds,
              "scores": ["distance", *sorted(transforms or {})],
              "brackets": [{"rate": name, "lower": _finite(lo), "upper": _finite(hi)}
                           for name, lo, hi in res.brackets]}
    return out, table, record


def fusion_transforms(metric_doc: dict | None, icp: np.ndarray | None, icp_ids, ids
                      ) -> dict[str, Callable[[np.ndarray], np.ndarray]]:
    """``{"fusion": f}`` where the recognition stage reports the fusion of this (fitted)
    matrix with ICP (`facegeo.eval.recognition.fuse` under the metric file's
    `fusion_rule`), so that the refinement keeps its decisions too; else ``{}``."""
    rule = fusion_rule(metric_doc)
    if rule is None or icp is None:
        return {}
    if [str(s) for s in icp_ids] != [str(s) for s in ids]:
        raise RecognitionError("refine: the ICP matrix lists other scans than the accepted "
                               "scans, in another order")
    icp = np.asarray(icp, dtype=np.float64)
    return {"fusion": lambda m: fuse([m, icp], rule["stats"], rule["weights"])}


def _finite(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def exact_parts(faces: Sequence[Face], weights, params=None) -> Callable[[np.ndarray], dict]:
    """``compute(pairs)`` for `gather`: `pair_distances`' four parts."""
    def compute(pairs):
        got = fs.pair_distances(faces, pairs, weights=weights, params=params,
                                show_progress=False)
        return {p: getattr(got, p) for p in PARTS}
    return compute
