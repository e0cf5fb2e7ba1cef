"""Recognition protocols on a distance matrix: identification (CMC, rank-1) and verification
(ROC, EER, verification rate at a fixed false-accept rate).

Pure numpy and pandas. Distances are dissimilarities: smaller means more alike.

Protocols (docs/method.md section 6):

- **Identification**: the gallery holds one scan per subject, of the gallery expression
  (``"neutral"`` by default; when a subject has several, the first by ``scan_id`` in string
  order); every other scan is a probe. A probe's rank is the position of its own subject's
  gallery scan among all gallery scans ordered by distance to the probe. The CMC gives, for
  each rank ``r``, the fraction of probes whose rank is at most ``r``; the rank-1 rate is
  ``CMC(1)``. Probes whose subject has no gallery scan cannot be identified in a closed set
  and are left out (and counted, ``n_probes_excluded``).
- **Verification**: every unordered pair of distinct scans, genuine when both belong to the
  same subject, impostor otherwise. A pair is accepted at threshold ``t`` when its distance is
  ``<= t``. The ROC lists, for every distinct distance used as a threshold, the false-accept
  rate (fraction of impostor pairs accepted) and the verification rate (fraction of genuine
  pairs accepted), starting from ``(0, 0)``.
- **Identification against means**: a (probes x subjects) matrix of distances from each probe
  to each subject's mean; the caller supplies the distance to the probe's own subject's mean
  computed without the probe (leave one out), see `leave_one_out_mean_distances`.

Matrices too large for memory: every protocol also takes a matrix that is only read a band of
rows at a time (``distances[r0:r1]``: a Zarr array of a matrix store, or `FusedMatrix`, the
fusion of such matrices computed band by band). Identification then holds the probes x gallery
block, verification the genuine scores and the compact ROC; the results are the same as from
the matrix in memory.

Ties are handled deterministically and pessimistically: a probe's rank counts every impostor
gallery entry at a distance ``<=`` the genuine one as ranked ahead of it (so a constant
distance matrix gives every probe rank ``n_gallery`` and a rank-1 rate of 0). In the ROC,
pairs with equal distances are accepted together at one threshold, so ties produce one
diagonal ROC segment, never an order-dependent staircase.

Interpolation: the ROC is treated as the polyline through its points. The equal error rate is
where that polyline crosses ``FAR = 1 - VR`` (linear interpolation between the two ROC points
that bracket the crossing; on a segment FAR and FRR are both linear in the segment parameter,
so the value is exact for the polyline). The verification rate at a target FAR is the largest
VR on the polyline at ``FAR <= target``: the top of any vertical segment at FAR below the
target, or the linear interpolation inside the segment that crosses the target. With fewer
than ``1 / target`` impostor pairs the target lies inside the first segment, so the value is
an interpolation between the VR at FAR 0 and at the first impostor accept; ``n_impostor`` is
reported with it so that a reader can judge.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from facegeo.core.errors import RecognitionError, ScanOrderError

SCAN_COLUMNS = ("scan_id", "subject", "expression")


# --------------------------------------------------------------------------- validation


def _check_matrix(distances: np.ndarray, name: str = "distances",
                  square: bool = True) -> np.ndarray:
    d = np.asarray(distances, dtype=np.float64)
    if d.ndim != 2:
        raise RecognitionError(f"{name}: expected a 2-D matrix, got shape {d.shape}")
    if square and d.shape[0] != d.shape[1]:
        raise RecognitionError(f"{name}: expected a square matrix, got shape {d.shape}")
    if not np.isfinite(d).all():
        bad = np.argwhere(~np.isfinite(d))[0]
        raise RecognitionError(
            f"{name}: non-finite entry at row {int(bad[0])}, column {int(bad[1])}")
    return d


def _check_scans(scans: pd.DataFrame, n: int) -> pd.DataFrame:
    if not isinstance(scans, pd.DataFrame):
        scans = pd.DataFrame(scans)
    missing = [c for c in SCAN_COLUMNS if c not in scans.columns]
    if missing:
        raise RecognitionError(f"scan table: missing columns {missing}")
    if len(scans) != n:
        raise RecognitionError(
            f"scan table: {len(scans)} rows but the distance matrix has {n} rows")
    scans = scans.reset_index(drop=True).copy()
    for c in SCAN_COLUMNS:
        scans[c] = scans[c].astype(str)
    dup = scans["scan_id"][scans["scan_id"].duplicated()]
    if len(dup):
        raise RecognitionError(f"scan table: duplicated scan_id {dup.iloc[0]!r}")
    return scans


#: Rows of a matrix read at a time when it is not in memory (the matrix stores' chunk rows).
ROWS_PER_CHUNK = 1024


def _in_memory(distances) -> bool:
    return isinstance(distances, (np.ndarray, list, tuple))


def _check_banded(distances, name: str = "distances") -> int:
    """The size n of a square matrix read by bands (its shape only: the bands are checked
    as they are read)."""
    shape = tuple(int(s) for s in getattr(distances, "shape", ()))
    if len(shape) != 2 or shape[0] != shape[1]:
        raise RecognitionError(f"{name}: expected a square matrix, got shape {shape}")
    return shape[0]


def _bands(distances, rows_per_chunk: int, name: str = "distances"
           ) -> Iterator[tuple[int, np.ndarray]]:
    """``(r0, distances[r0:r0 + rows_per_chunk])`` over the matrix, each band checked finite."""
    n = _check_banded(distances, name)
    if int(rows_per_chunk) < 1:
        raise RecognitionError(f"rows_per_chunk must be at least 1, got {rows_per_chunk}")
    for r0 in range(0, n, int(rows_per_chunk)):
        r1 = min(n, r0 + int(rows_per_chunk))
        yield r0, _check_matrix(distances[r0:r1], f"{name} rows {r0}-{r1 - 1}", square=False)


def _submatrix(distances, rows: np.ndarray, cols: np.ndarray,
               rows_per_chunk: int = ROWS_PER_CHUNK) -> np.ndarray:
    """``distances[np.ix_(rows, cols)]`` of a matrix in memory, or of one read by bands (each
    band checked finite); (len(rows), len(cols)) float."""
    if _in_memory(distances):
        return _check_matrix(distances)[np.ix_(rows, cols)]
    out = np.empty((len(rows), len(cols)), dtype=np.float64)
    for r0, band in _bands(distances, rows_per_chunk):
        sel = np.flatnonzero((rows >= r0) & (rows < r0 + len(band)))
        out[sel] = band[rows[sel] - r0][:, cols]
    return out


# --------------------------------------------------------------------------- ranks and CMC


def genuine_ranks(distances: np.ndarray, genuine: np.ndarray) -> np.ndarray:
    """Rank of the genuine gallery entry of each probe, ties counted against it.

    Parameters
    ----------
    distances : (p, g) float
        Distance from each probe to each gallery entry.
    genuine : (p,) int
        Column of each probe's genuine gallery entry.

    Returns
    -------
    (p,) int
        ``1 + #{j != genuine : d[i, j] <= d[i, genuine]}``; 1 is a correct first match.
    """
    d = _check_matrix(distances, square=False)
    genuine = np.asarray(genuine, dtype=np.int64)
    if genuine.shape != (d.shape[0],):
        raise RecognitionError(f"genuine: expected shape ({d.shape[0]},), got {genuine.shape}")
    if len(genuine) and (genuine.min() < 0 or genuine.max() >= d.shape[1]):
        raise RecognitionError("genuine: column index out of range")
    rows = np.arange(d.shape[0])
    own = d[rows, genuine]
    ahead = (d <= own[:, None]).sum(axis=1) - 1  # minus the genuine entry itself
    return (1 + ahead).astype(np.int64)


def cmc_curve(ranks: np.ndarray, n_gallery: int) -> pd.DataFrame:
    """Cumulative match characteristic from genuine ranks.

    Parameters
    ----------
    ranks : (p,) int
        Genuine ranks, ``1 <= rank <= n_gallery``.
    n_gallery : int

    Returns
    -------
    DataFrame
        Columns ``rank`` (1 .. n_gallery) and ``rate`` (fraction of probes with rank <= r).
    """
    ranks = np.asarray(ranks, dtype=np.int64)
    r = np.arange(1, n_gallery + 1)
    if len(ranks) == 0:
        raise RecognitionError("cmc: no probes")
    counts = np.bincount(ranks, minlength=n_gallery + 1)[1: n_gallery + 1]
    return pd.DataFrame({"rank": r, "rate": np.cumsum(counts) / len(ranks)})


# --------------------------------------------------------------------------- identification


def choose_gallery(scans: pd.DataFrame, gallery_expression: str = "neutral") -> pd.Series:
    """One gallery scan per subject: the first scan (by ``scan_id``) of `gallery_expression`.

    Parameters
    ----------
    scans : DataFrame
        Columns ``scan_id``, ``subject``, ``expression``.
    gallery_expression : str

    Returns
    -------
    Series
        Index: subject (sorted); values: the row position of its gallery scan in `scans`.
    """
    scans = scans.reset_index(drop=True)
    sel = scans[scans["expression"].astype(str) == str(gallery_expression)]
    if sel.empty:
        raise RecognitionError(
            f"gallery: no scan with expression {gallery_expression!r} "
            f"(expressions present: {sorted(scans['expression'].astype(str).unique())})")
    sel = sel.assign(_pos=sel.index).sort_values(["subject", "scan_id"], kind="stable")
    first = sel.groupby("subject", sort=True)["_pos"].first()
    return first.astype(np.int64)


def identification(distances: np.ndarray, scans: pd.DataFrame,
                   gallery_expression: str = "neutral",
                   rows_per_chunk: int = ROWS_PER_CHUNK) -> dict[str, Any]:
    """Closed-set identification, one gallery scan per subject, every other scan a probe.

    Parameters
    ----------
    distances : (n, n) float
        Distances between all scans (rows and columns in the order of `scans`): an array,
        or anything read by bands of rows (``distances[r0:r1]``: a Zarr array,
        `FusedMatrix`), of which only the probes x gallery block is held.
    scans : DataFrame
        ``n`` rows with columns ``scan_id``, ``subject``, ``expression``.
    gallery_expression : str
        Expression of the gallery scans.
    rows_per_chunk : int
        Rows read at a time from a matrix not in memory.

    Returns
    -------
    dict
        ``rank1`` (float), ``cmc`` (DataFrame rank, rate), ``ranks`` (DataFrame scan_id,
        subject, rank), ``gallery`` (list of gallery scan ids), ``n_gallery``, ``n_probes``,
        ``n_probes_excluded`` (probes of subjects without a gallery scan).
    """
    n = _check_matrix(distances).shape[0] if _in_memory(distances) else _check_banded(distances)
    scans = _check_scans(scans, n)
    gallery = choose_gallery(scans, gallery_expression)
    gpos = gallery.to_numpy()
    gsubjects = gallery.index.to_numpy().astype(str)
    is_gallery = np.zeros(len(scans), dtype=bool)
    is_gallery[gpos] = True
    subject_col = {s: j for j, s in enumerate(gsubjects)}
    probe_mask = ~is_gallery & scans["subject"].isin(subject_col).to_numpy()
    excluded = int((~is_gallery & ~probe_mask).sum())
    probes = np.flatnonzero(probe_mask)
    if len(probes) == 0:
        raise RecognitionError("identification: no probe scans (every scan is in the gallery)")
    genuine = np.array([subject_col[s] for s in scans["subject"].to_numpy()[probes]])
    ranks = genuine_ranks(_submatrix(distances, probes, gpos, rows_per_chunk), genuine)
    cmc = cmc_curve(ranks, len(gpos))
    return {
        "rank1": float(cmc["rate"].iloc[0]),
        "cmc": cmc,
        "ranks": pd.DataFrame({"scan_id": scans["scan_id"].to_numpy()[probes],
                               "subject": scans["subject"].to_numpy()[probes],
                               "rank": ranks}),
        "gallery": scans["scan_id"].to_numpy()[gpos].tolist(),
        "n_gallery": int(len(gpos)),
        "n_probes": int(len(probes)),
        "n_probes_excluded": excluded,
    }


def identification_against_means(distances: np.ndarray, probe_subjects, subjects,
                                 probe_ids=None) -> dict[str, Any]:
    """Identification of probes against one mean per subject.

    Parameters
    ----------
    distances : (p, s) float
        Distance from each probe to each subject's mean. For the probe's own subject the
        entry must come from a mean computed without the probe (see
        `leave_one_out_mean_distances`); this function cannot check that.
    probe_subjects : (p,) str
        Subject of each probe.
    subjects : (s,) str
        Subject of each column.
    probe_ids : (p,) str, optional
        Probe scan ids, for the per-probe table.

    Returns
    -------
    dict
        ``rank1``, ``cmc``, ``ranks``, ``n_gallery`` (= s), ``n_probes``.
    """
    d = _check_matrix(distances, "mean distances", square=False)
    subjects = [str(s) for s in subjects]
    probe_subjects = [str(s) for s in probe_subjects]
    if len(subjects) != d.shape[1]:
        raise RecognitionError(
            f"mean distances: {d.shape[1]} columns but {len(subjects)} subjects")
    if len(set(subjects)) != len(subjects):
        raise RecognitionError("mean distances: subjects are not unique")
    if len(probe_subjects) != d.shape[0]:
        raise RecognitionError(
            f"mean distances: {d.shape[0]} rows but {len(probe_subjects)} probe subjects")
    col = {s: j for j, s in enumerate(subjects)}
    unknown = [s for s in probe_subjects if s not in col]
    if unknown:
        raise RecognitionError(f"mean distances: probe subject {unknown[0]!r} has no mean")
    genuine = np.array([col[s] for s in probe_subjects], dtype=np.int64)
    ranks = genuine_ranks(d, genuine)
    cmc = cmc_curve(ranks, d.shape[1])
    ids = list(probe_ids) if probe_ids is not None else list(range(d.shape[0]))
    return {
        "rank1": float(cmc["rate"].iloc[0]),
        "cmc": cmc,
        "ranks": pd.DataFrame({"scan_id": ids, "subject": probe_subjects, "rank": ranks}),
        "n_gallery": int(d.shape[1]),
        "n_probes": int(d.shape[0]),
    }


def leave_one_out_mean_distances(to_means: np.ndarray, to_own_loo_mean: np.ndarray,
                                 probe_subjects, subjects) -> np.ndarray:
    """Assemble the (probes x subjects) matrix used by `identification_against_means`.

    Parameters
    ----------
    to_means : (p, s) float
        Distance from each probe to each subject's mean over all of that subject's scans.
    to_own_loo_mean : (p,) float
        Distance from each probe to its own subject's mean computed without the probe.
    probe_subjects : (p,) str
    subjects : (s,) str

    Returns
    -------
    (p, s) float
        `to_means` with each probe's own-subject entry replaced by `to_own_loo_mean`.
    """
    d = _check_matrix(to_means, "to_means", square=False).copy()
    loo = np.asarray(to_own_loo_mean, dtype=np.float64)
    if loo.shape != (d.shape[0],):
        raise RecognitionError(f"to_own_loo_mean: expected shape ({d.shape[0]},), got {loo.shape}")
    col = {str(s): j for j, s in enumerate(subjects)}
    cols = np.array([col[str(s)] for s in probe_subjects], dtype=np.int64)
    d[np.arange(d.shape[0]), cols] = loo
    return d


# --------------------------------------------------------------------------- verification


def pair_labels(distances: np.ndarray, subjects) -> tuple[np.ndarray, np.ndarray]:
    """Distances and genuine flags of every unordered pair ``i < j``.

    Parameters
    ----------
    distances : (n, n) float
        Read from the upper triangle only.
    subjects : (n,) str

    Returns
    -------
    scores : (n (n - 1) / 2,) float
    genuine : (n (n - 1) / 2,) bool
    """
    d = _check_matrix(distances)
    subjects = np.asarray([str(s) for s in subjects])
    if len(subjects) != d.shape[0]:
        raise RecognitionError(f"subjects: {len(subjects)} entries for a {d.shape} matrix")
    i, j = np.triu_indices(d.shape[0], k=1)
    return d[i, j], subjects[i] == subjects[j]


def roc_curve(scores: np.ndarray, genuine: np.ndarray) -> pd.DataFrame:
    """ROC of a distance score: accept a pair when its distance is ``<= t``.

    Parameters
    ----------
    scores : (m,) float
        Pair distances.
    genuine : (m,) bool
        Whether each pair is genuine.

    Returns
    -------
    DataFrame
        Columns ``threshold``, ``far``, ``vr``; first row ``(-inf, 0, 0)``, then one row per
        distinct score in increasing order; non-decreasing in ``far`` and ``vr``.
    """
    scores = np.asarray(scores, dtype=np.float64)
    genuine = np.asarray(genuine, dtype=bool)
    n_gen, n_imp = int(genuine.sum()), int((~genuine).sum())
    if n_gen == 0:
        raise RecognitionError("verification: no genuine pairs (every subject has one scan)")
    if n_imp == 0:
        raise RecognitionError("verification: no impostor pairs (only one subject)")
    thresholds, inverse = np.unique(scores, return_inverse=True)
    gen_counts = np.bincount(inverse[genuine], minlength=len(thresholds))
    imp_counts = np.bincount(inverse[~genuine], minlength=len(thresholds))
    far = np.concatenate([[0.0], np.cumsum(imp_counts) / n_imp])
    vr = np.concatenate([[0.0], np.cumsum(gen_counts) / n_gen])
    return pd.DataFrame({"threshold": np.concatenate([[-np.inf], thresholds]),
                         "far": far, "vr": vr})


def compact_roc_curve(genuine_scores: np.ndarray,
                      impostor_chunks: Iterable[np.ndarray]) -> pd.DataFrame:
    """The ROC polyline of `roc_curve`, without the points inside its straight runs, from the
    genuine scores and the impostor scores in chunks (never all at once).

    Between two consecutive distinct genuine scores the ROC of `roc_curve` runs horizontally
    (only the FAR grows, at each impostor score); its inner points lie on the segment between
    the run's ends. So the polyline is the same with only: ``(-inf, 0, 0)``; each distinct
    genuine score; and, where impostor scores fall strictly between two genuine scores (or
    beyond the last), the run's end at the largest of them. EER, VR at a FAR and the partial
    AUC read from it are those of the whole ROC (to rounding), from at most ``2 g + 2`` rows
    (g distinct genuine scores) instead of one per distinct score: with a few genuine pairs
    a subject, thousands of rows where the whole curve has millions.

    Parameters
    ----------
    genuine_scores : (g,) float
        Distances of the genuine pairs.
    impostor_chunks : iterable of (k,) float
        Distances of the impostor pairs, in any number of chunks.

    Returns
    -------
    DataFrame
        Columns ``threshold``, ``far``, ``vr`` as `roc_curve`'s, non-decreasing.
    """
    return _compact_roc(genuine_scores, impostor_chunks)[0]


def _compact_roc(genuine_scores: np.ndarray, impostor_chunks: Iterable[np.ndarray]
                 ) -> tuple[pd.DataFrame, int, int]:
    """`compact_roc_curve`, with the numbers of genuine and impostor pairs."""
    genuine_scores = np.asarray(genuine_scores, dtype=np.float64).ravel()
    if genuine_scores.size == 0:
        raise RecognitionError("verification: no genuine pairs (every subject has one scan)")
    g, gen_counts = np.unique(genuine_scores, return_counts=True)
    m = len(g)
    # bins 2k: impostors strictly between g[k-1] and g[k] (k = m: above g[-1]); 2k+1: == g[k]
    counts = np.zeros(2 * m + 1, dtype=np.int64)
    largest = np.full(2 * m + 1, -np.inf)
    between_counts, equal_counts = counts[0::2], counts[1::2]   # views
    between_largest = largest[0::2]
    for chunk in impostor_chunks:
        x = np.sort(np.asarray(chunk, dtype=np.float64).ravel())
        if x.size == 0:
            continue
        lo = np.searchsorted(x, g, side="left")
        hi = np.searchsorted(x, g, side="right")
        ends = np.append(lo, x.size)          # bin 2k: x[starts[k]:ends[k]]
        between = ends - np.insert(hi, 0, 0)
        between_counts += between
        equal_counts += hi - lo
        some = between > 0
        between_largest[some] = np.maximum(between_largest[some], x[ends[some] - 1])
    n_imp = int(counts.sum())
    if n_imp == 0:
        raise RecognitionError("verification: no impostor pairs (only one subject)")
    n_gen = int(gen_counts.sum())
    thresholds, far, vr = [-np.inf], [0.0], [0.0]
    imp, gen = 0, 0
    for k in range(m + 1):
        if counts[2 * k]:   # a horizontal run ends at its largest impostor score
            imp += int(counts[2 * k])
            thresholds.append(float(largest[2 * k]))
            far.append(imp / n_imp)
            vr.append(gen / n_gen)
        if k == m:
            break
        imp += int(counts[2 * k + 1])
        gen += int(gen_counts[k])
        thresholds.append(float(g[k]))
        far.append(imp / n_imp)
        vr.append(gen / n_gen)
    return pd.DataFrame({"threshold": thresholds, "far": far, "vr": vr}), n_gen, n_imp


def equal_error_rate(roc: pd.DataFrame) -> float:
    """Where the ROC polyline crosses ``FAR = 1 - VR`` (linear interpolation).

    Parameters
    ----------
    roc : DataFrame
        As returned by `roc_curve`.

    Returns
    -------
    float
        The equal error rate, in [0, 1].
    """
    far = roc["far"].to_numpy()
    frr = 1.0 - roc["vr"].to_numpy()
    f = far - frr  # non-decreasing: -1 at the start, +1 at the end
    k = int(np.argmax(f >= 0))  # first point at or past the crossing (f[-1] = 1 >= 0)
    if f[k] == 0 or k == 0:
        return float(far[k])
    a = -f[k - 1] / (f[k] - f[k - 1])  # f[k-1] < 0 <= f[k]
    return float(far[k - 1] + a * (far[k] - far[k - 1]))


def vr_at_far(roc: pd.DataFrame, target: float) -> float:
    """Largest verification rate on the ROC polyline at ``FAR <= target``.

    Parameters
    ----------
    roc : DataFrame
        As returned by `roc_curve`.
    target : float
        False-accept rate, in [0, 1].

    Returns
    -------
    float
    """
    if not 0.0 <= target <= 1.0:
        raise RecognitionError(f"target FAR {target} outside [0, 1]")
    far = roc["far"].to_numpy()
    vr = roc["vr"].to_numpy()
    best = float(vr[far <= target].max())  # far[0] = 0, so never empty
    k = int(np.searchsorted(far, target, side="right"))  # first point with far > target
    if k < len(far):
        a = (target - far[k - 1]) / (far[k] - far[k - 1])
        best = max(best, float(vr[k - 1] + a * (vr[k] - vr[k - 1])))
    return best


def partial_auc(roc: pd.DataFrame, max_far: float) -> float:
    """Normalised partial area under the ROC polyline, ``(1 / max_far) int_0^max_far VR dFAR``.

    Parameters
    ----------
    roc : DataFrame
        As returned by `roc_curve`.
    max_far : float
        Upper end of the false-accept range, in (0, 1].

    Returns
    -------
    float
        In [0, 1]; 1 when every genuine pair is accepted before any impostor pair.
    """
    if not 0.0 < max_far <= 1.0:
        raise RecognitionError(f"partial AUC: max_far {max_far} outside (0, 1]")
    far = roc["far"].to_numpy(dtype=np.float64)
    vr = roc["vr"].to_numpy(dtype=np.float64)
    k = int(np.searchsorted(far, max_far, side="right"))   # points with far <= max_far
    xs, ys = far[:k], vr[:k]
    if k < len(far):                                        # cut the crossing segment
        a = (max_far - far[k - 1]) / (far[k] - far[k - 1])
        xs = np.r_[xs, max_far]
        ys = np.r_[ys, vr[k - 1] + a * (vr[k] - vr[k - 1])]
    return float(np.sum(0.5 * (ys[1:] + ys[:-1]) * np.diff(xs)) / max_far)


def verification(distances: np.ndarray, scans: pd.DataFrame,
                 far_target: float = 0.001) -> dict[str, Any]:
    """Verification over all unordered pairs of scans.

    Parameters
    ----------
    distances : (n, n) float
    scans : DataFrame
        Columns ``scan_id``, ``subject``, ``expression``.
    far_target : float
        FAR at which the verification rate is read.

    Returns
    -------
    dict
        ``roc`` (DataFrame threshold, far, vr: `compact_roc_curve`, the ROC without the
        points inside its straight runs), ``eer``, ``vr_at_far`` (float), ``far_target``,
        ``n_pairs``, ``n_genuine``, ``n_impostor``.
    """
    d = _check_matrix(distances)
    scans = _check_scans(scans, d.shape[0])
    scores, genuine = pair_labels(d, scans["subject"].to_numpy())
    return _verification(scores[genuine], [scores[~genuine]], far_target)


def verification_in_chunks(distances, scans: pd.DataFrame, far_target: float = 0.001,
                           rows_per_chunk: int = ROWS_PER_CHUNK) -> dict[str, Any]:
    """`verification` of a matrix read a block of rows at a time (e.g. a Zarr array of a
    matrix store too large for memory): the same result, holding the genuine scores, one
    block of rows and the compact ROC.

    Parameters
    ----------
    distances : (n, n) array-like
        Anything sliced as ``distances[r0:r1]`` (numpy, a zarr array); the upper triangle
        is read.
    scans : DataFrame
        Columns ``scan_id``, ``subject``, ``expression``, in the matrix order.
    far_target : float
    rows_per_chunk : int
        Rows read at a time (``rows_per_chunk x n`` floats).
    """
    n = _check_banded(distances)
    scans = _check_scans(scans, n)
    subjects = scans["subject"].astype(str).to_numpy()

    def blocks():
        for r0, block in _bands(distances, rows_per_chunk):
            i, j = np.nonzero(np.arange(r0, r0 + len(block))[:, None] < np.arange(n)[None, :])
            yield block[i, j], subjects[r0 + i] == subjects[j]

    genuine = np.concatenate([sc[g] for sc, g in blocks()])
    return _verification(genuine, (sc[~g] for sc, g in blocks()), far_target)


def _verification(genuine_scores: np.ndarray, impostor_chunks: Iterable[np.ndarray],
                  far_target: float) -> dict[str, Any]:
    """`verification`'s result from the genuine scores and the impostor scores in chunks."""
    roc, n_gen, n_imp = _compact_roc(genuine_scores, impostor_chunks)
    return {
        "roc": roc,
        "eer": equal_error_rate(roc),
        "vr_at_far": vr_at_far(roc, far_target),
        "far_target": float(far_target),
        "n_pairs": n_gen + n_imp,
        "n_genuine": n_gen,
        "n_impostor": n_imp,
    }


# --------------------------------------------------------------------------- one method


def rank1_by_expression(ranks: pd.DataFrame, scans: pd.DataFrame) -> dict[str, float]:
    """Rank-1 rate of the probes of each expression.

    Parameters
    ----------
    ranks : DataFrame
        ``scan_id``, ``rank`` of every probe (`identification`).
    scans : DataFrame
        ``scan_id``, ``expression`` of every scan.

    Returns
    -------
    dict
        Expression -> fraction of its probes ranked first, in the order expressions first
        appear in `scans`.
    """
    expr = dict(zip(scans["scan_id"].astype(str), scans["expression"].astype(str)))
    table = pd.DataFrame({"expression": [expr[str(s)] for s in ranks["scan_id"]],
                          "hit": np.asarray(ranks["rank"]) == 1})
    order = [e for e in dict.fromkeys(scans["expression"].astype(str)) if e in
             set(table["expression"])]
    rates = table.groupby("expression")["hit"].mean()
    return {e: float(rates[e]) for e in order}


def z_normalise(distances: np.ndarray, mean: float, std: float) -> np.ndarray:
    """``(d - mean) / std``: a score normalised by impostor statistics (of a training set)."""
    if not (np.isfinite(mean) and np.isfinite(std) and std > 0):
        raise RecognitionError(f"z-normalisation needs a finite mean and a positive standard "
                               f"deviation, got {mean}, {std}")
    return (np.asarray(distances, dtype=np.float64) - mean) / std


class FusedMatrix:
    """Score-level fusion (`fuse`) of matrices read a band of rows at a time:
    ``fused[r0:r1]`` computes those rows of the fused matrix from the same rows of every
    input, so that a fusion of matrices too large for memory is never held whole.

    Parameters
    ----------
    matrices : sequence of (n, n) float
        Arrays, or anything read by bands of rows (``m[r0:r1]``: Zarr arrays).
    stats : sequence of (mean, std)
        Impostor statistics of each input on a training set.
    weights : sequence of float >= 0, optional
        Weight of each z-score; all 1 (the plain sum) when omitted.
    """

    def __init__(self, matrices, stats, weights=None):
        matrices = [_check_matrix(m, "fusion input") if _in_memory(m) else m for m in matrices]
        if len(matrices) != len(stats) or not matrices:
            raise RecognitionError("fusion: one (mean, std) per matrix is needed")
        sizes = {_check_banded(m, "fusion input") for m in matrices}
        if len(sizes) != 1:
            raise RecognitionError(f"fusion: the matrices differ in size ({sorted(sizes)})")
        if weights is None:
            weights = [1.0] * len(matrices)
        weights = [float(w) for w in weights]
        if len(weights) != len(matrices) or not all(np.isfinite(w) and w >= 0
                                                    for w in weights) \
                or not any(w > 0 for w in weights):
            raise RecognitionError(f"fusion: one finite weight >= 0 per matrix is needed (not "
                                   f"all 0), got {weights}")
        stats = [(float(m), float(s)) for m, s in stats]
        for mean, std in stats:
            z_normalise(np.zeros(0), mean, std)  # checks the statistics
        self.matrices, self.stats, self.weights = matrices, stats, weights
        self.shape = (sizes.pop(),) * 2

    def __len__(self) -> int:
        return self.shape[0]

    def __getitem__(self, rows) -> np.ndarray:
        if not isinstance(rows, slice) or rows.step not in (None, 1):
            raise RecognitionError("a fused matrix is read by bands of rows (fused[r0:r1])")
        r0, r1, _ = rows.indices(self.shape[0])
        r1 = max(r0, r1)
        out = sum(w * z_normalise(_check_matrix(m[r0:r1], f"fusion input rows {r0}-{r1 - 1}",
                                                square=False), *st)
                  for m, st, w in zip(self.matrices, self.stats, self.weights))
        k = np.arange(r0, r1)
        out[k - r0, k] = 0.0  # a scan against itself
        return out


def fuse(matrices, stats, weights=None) -> np.ndarray:
    """Score-level fusion: the weighted sum of the z-normalised distance matrices (docs/method.md
    section 7), each normalised by the (mean, std) of its impostor pairs on a training set.

    Parameters
    ----------
    matrices : sequence of (n, n) float
    stats : sequence of (mean, std)
    weights : sequence of float >= 0, optional
        Weight of each z-score (a fusion rule fitted on training pairs); all 1 (the plain
        sum) when omitted.

    Returns
    -------
    (n, n) float
        With a zero diagonal (a scan against itself). `FusedMatrix` gives the same rows a
        band at a time.
    """
    fused = FusedMatrix(matrices, stats, weights)
    return fused[0:fused.shape[0]]


def evaluate(distances: np.ndarray, scans: pd.DataFrame, gallery_expression: str = "neutral",
             far_target: float = 0.001, rows_per_chunk: int = ROWS_PER_CHUNK
             ) -> tuple[dict[str, Any], pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    """Identification and verification of one distance matrix (in memory, or read by bands
    of `rows_per_chunk` rows: a Zarr array, `FusedMatrix`; the same results).

    Returns
    -------
    summary : dict
        ``rank1``, ``rank1_by_expression`` (expression -> rank-1 of its probes), ``eer``,
        ``vr_at_far_<target>`` (e.g. ``vr_at_far_0.001``), ``n_gallery``,
        ``n_probes``, ``n_probes_excluded``, ``n_pairs``, ``n_genuine``, ``n_impostor``,
        ``gallery_expression``; plain Python types (JSON-ready).
    cmc : DataFrame
        ``rank``, ``rate``.
    roc : DataFrame
        ``threshold``, ``far``, ``vr``.
    ranks : DataFrame
        ``scan_id``, ``subject``, ``rank`` of every probe.
    """
    ident = identification(distances, scans, gallery_expression, rows_per_chunk)
    verif = (verification(distances, scans, far_target) if _in_memory(distances) else
             verification_in_chunks(distances, scans, far_target, rows_per_chunk))
    summary = {
        "rank1": ident["rank1"],
        "rank1_by_expression": rank1_by_expression(ident["ranks"], scans),
        "eer": verif["eer"],
        f"vr_at_far_{far_target:g}": verif["vr_at_far"],
        "n_gallery": ident["n_gallery"],
        "n_probes": ident["n_probes"],
        "n_probes_excluded": ident["n_probes_excluded"],
        "n_pairs": verif["n_pairs"],
        "n_genuine": verif["n_genuine"],
        "n_impostor": verif["n_impostor"],
        "gallery_expression": str(gallery_expression),
    }
    return summary, ident["cmc"], verif["roc"], ident["ranks"]


# --------------------------------------------------------------------------- matrix stores


def assemble_symmetric(blocks, ids, subset: bool = False) -> np.ndarray:
    """Assemble a symmetric (n, n) matrix from blocks of rows and columns.

    Parameters
    ----------
    blocks : iterable of (row_ids, col_ids, values)
        ``values`` is (len(row_ids), len(col_ids)); every unordered pair of distinct ids must
        be covered by at least one block (in either orientation); where blocks overlap they
        must agree. The diagonal is 0.
    ids : sequence of str, length n
        The order of the matrix.
    subset : bool
        Blocks may hold ids outside `ids` (e.g. blocks computed over every scan of a data
        set, gathered for its accepted scans): their rows and columns are dropped. Without
        it an unknown id is an error.

    Returns
    -------
    (n, n) float
    """
    out = np.full((len(ids), len(ids)), np.nan)
    blocks = list(blocks)
    assemble_symmetric_into(out, lambda: blocks, ids, subset=subset)
    return out


def assemble_symmetric_into(target, blocks, ids, subset: bool = False,
                            rows_per_band: int | None = None) -> None:
    """`assemble_symmetric` written into `target` a band of rows at a time: a matrix store's
    array (`facegeo.io.store.create_matrices`) is filled without the matrix ever whole in
    memory, each band written once, whole chunks.

    Parameters
    ----------
    target : (n, n) array-like, float
        Written in place, ``target[r0:r1] = band`` (numpy, zarr).
    blocks : callable
        Returns a fresh iterable of ``(row_ids, col_ids, values)`` (as `assemble_symmetric`'s
        blocks); called once per band.
    ids, subset
        As `assemble_symmetric`.
    rows_per_band : int, optional
        Rows assembled in memory at a time (``rows_per_band x n`` floats); default the
        target's chunk rows (zarr), or every row.

    Raises
    ------
    RecognitionError
        Duplicated or unknown ids, a block of the wrong shape, blocks that disagree, or a pair
        no block covers.
    """
    ids = [str(i) for i in ids]
    pos = {s: k for k, s in enumerate(ids)}
    if len(pos) != len(ids):
        raise RecognitionError("assemble: duplicated ids")
    n = len(ids)
    if tuple(target.shape) != (n, n):
        raise RecognitionError(f"assemble: target has shape {tuple(target.shape)}, "
                               f"expected {(n, n)}")
    band_rows = int(rows_per_band or (getattr(target, "chunks", None) or (n,))[0] or 1)
    missing_total, first = 0, None
    for r0 in range(0, max(n, 1), band_rows):
        r1 = min(n, r0 + band_rows)
        band = np.full((r1 - r0, n), np.nan)
        for b, (r, c, values) in enumerate(_indexed_blocks(blocks(), pos, subset)):
            # the block as written (its rows in the band), then transposed (its columns)
            for a, bb, v in ((r, c, values), (c, r, values.T)):
                inside = (a >= r0) & (a < r1)
                if not inside.any():
                    continue
                a_in, v_in = a[inside] - r0, v[inside]
                prev = band[np.ix_(a_in, bb)]
                off = (a[inside][:, None] != bb[None, :])
                clash = off & ~np.isnan(prev) & ~np.isclose(prev, v_in, rtol=1e-9, atol=0.0)
                if clash.any():
                    i, j = np.argwhere(clash)[0]
                    raise RecognitionError(
                        f"assemble: block {b} disagrees at ({ids[a_in[i] + r0]}, "
                        f"{ids[bb[j]]}): {v_in[i, j]} vs {prev[i, j]}")
                band[np.ix_(a_in, bb)] = np.where(off, v_in, prev)
        k = np.arange(r1 - r0)
        band[k, r0 + k] = 0.0
        nan = np.isnan(band)
        if nan.any():
            missing_total += int(nan.sum())
            if first is None:
                i, j = np.argwhere(nan)[0]
                first = (ids[r0 + i], ids[j])
        target[r0:r1] = band
    if first is not None:
        raise RecognitionError(f"assemble: no block covers the pair ({first[0]}, {first[1]}) "
                               f"({missing_total // 2} pairs missing)")


def _indexed_blocks(blocks, pos, subset):
    """Each block as (row indices, column indices, (r, c) values), checked."""
    for b, (rows, cols, values) in enumerate(blocks):
        values = np.asarray(values, dtype=np.float64)
        if subset:
            keep_r = [k for k, s in enumerate(rows) if str(s) in pos]
            keep_c = [k for k, s in enumerate(cols) if str(s) in pos]
            if values.shape == (len(rows), len(cols)):
                values = values[np.ix_(keep_r, keep_c)]
            rows, cols = [rows[k] for k in keep_r], [cols[k] for k in keep_c]
        unknown = [s for s in [*rows, *cols] if str(s) not in pos]
        if unknown:
            raise RecognitionError(f"assemble: block {b} has unknown id {unknown[0]!r}")
        if values.shape != (len(rows), len(cols)):
            raise RecognitionError(f"assemble: block {b} values have shape {values.shape}, "
                                   f"expected {(len(rows), len(cols))}")
        yield (np.array([pos[str(s)] for s in rows], dtype=np.int64),
               np.array([pos[str(s)] for s in cols], dtype=np.int64), values)


def pairs_table(matrices: dict[str, np.ndarray], scans: pd.DataFrame) -> pd.DataFrame:
    """Long table of every unordered pair ``i < j``: ids, subjects, genuine flag, each matrix."""
    return pd.concat(list(pairs_tables(matrices, scans)), ignore_index=True)


def pairs_tables(matrices: dict[str, np.ndarray], scans: pd.DataFrame,
                 max_pairs: int = 1_000_000) -> Iterator[pd.DataFrame]:
    """`pairs_table` in consecutive pieces, whole rows ``i`` of the upper triangle at a time
    and about `max_pairs` pairs a piece (at least one row), so that the table of a large data
    set (8 million pairs at 4,000 scans) is written without being held whole; the pieces in
    order are `pairs_table`. At least one piece (empty with fewer than two scans).

    Parameters
    ----------
    matrices : dict of (n, n) float
    scans : DataFrame, n rows
        Columns ``scan_id``, ``subject``.
    max_pairs : int >= 1
    """
    n = len(scans)
    sid = scans["scan_id"].astype(str).to_numpy()
    sub = scans["subject"].astype(str).to_numpy()
    arrays = {name: np.asarray(m) for name, m in matrices.items()}
    start = 0
    while True:
        # rows start..stop-1 hold sum(n - 1 - r) pairs
        stop, pairs = start, 0
        while stop < n and (stop == start or pairs + n - 1 - stop <= max_pairs):
            pairs += n - 1 - stop
            stop += 1
        rows = np.arange(start, stop)
        counts = n - 1 - rows
        i = np.repeat(rows, counts)
        j = np.arange(len(i)) - np.repeat(np.cumsum(counts) - counts, counts) \
            + np.repeat(rows + 1, counts)
        piece = pd.DataFrame({"scan_a": sid[i], "scan_b": sid[j], "subject_a": sub[i],
                              "subject_b": sub[j], "genuine": sub[i] == sub[j]})
        for name, m in arrays.items():
            piece[name] = m[i, j]
        yield piece
        start = stop
        if start >= n - 1:
            return


# --------------------------------------------------------------------------- rejected scans


def protocol_probes(all_scans: pd.DataFrame, gallery_expression: str | None) -> set[str]:
    """The probes of the identification protocol on every scan, rejected ones included.

    Parameters
    ----------
    all_scans : DataFrame
        ``scan_id``, ``subject``, ``expression`` of every scan.
    gallery_expression : str or None
        The gallery is `choose_gallery` on `all_scans`; the probes are every other scan of a
        subject with a gallery scan. None: every scan is a probe (against Karcher means).

    Returns
    -------
    set of str
        Probe scan ids.
    """
    all_scans = all_scans.reset_index(drop=True)
    ids = all_scans["scan_id"].astype(str)
    if gallery_expression is None:
        return set(ids)
    gallery = choose_gallery(all_scans, gallery_expression)
    is_gallery = np.zeros(len(all_scans), dtype=bool)
    is_gallery[gallery.to_numpy()] = True
    has_gallery = all_scans["subject"].astype(str).isin(gallery.index.astype(str))
    return set(ids[~is_gallery & has_gallery.to_numpy()])


#: Edges of the ``|yaw|`` bins (degrees) rates are reported in: [0, 10), [10, 20), [20, 30)
#: and 30 or more (the manifest's ``yaw`` column, `facegeo.data.manifest`).
YAW_BIN_EDGES = (0.0, 10.0, 20.0, 30.0)


def yaw_bin(yaw: float) -> str:
    """The label of the `YAW_BIN_EDGES` bin of ``|yaw|`` (degrees): ``"0-10"``, ...,
    ``"30+"``; ``""`` when `yaw` is NaN (not known)."""
    if not np.isfinite(yaw):
        return ""
    a = abs(float(yaw))
    edges = YAW_BIN_EDGES
    for lo, hi in zip(edges[:-1], edges[1:]):
        if lo <= a < hi:
            return f"{lo:g}-{hi:g}"
    return f"{edges[-1]:g}+"


def protocol_groups(all_scans: pd.DataFrame) -> dict[str, pd.Series]:
    """The groups of scans rates are reported for, from the scan table's optional columns.

    Parameters
    ----------
    all_scans : DataFrame
        The scan table; optional columns ``yaw`` (degrees, numbers or text, empty when not
        known) and ``mouth`` (``open``, ``closed`` or empty).

    Returns
    -------
    dict
        ``"yaw"`` (bin labels of `yaw_bin`) and ``"mouth"``, each a Series of labels by
        scan id (``""``: not known), present only when some scan has a label.
    """
    ids = all_scans["scan_id"].astype(str).to_numpy()
    out: dict[str, pd.Series] = {}
    if "yaw" in all_scans.columns:
        yaw = pd.to_numeric(all_scans["yaw"].replace("", np.nan), errors="coerce")
        labels = [yaw_bin(v) for v in yaw.to_numpy(dtype=np.float64)]
        if any(labels):
            out["yaw"] = pd.Series(labels, index=ids)
    if "mouth" in all_scans.columns:
        labels = all_scans["mouth"].fillna("").astype(str).to_numpy()
        if any(labels):
            out["mouth"] = pd.Series(labels, index=ids)
    return out


def rates_by_group(ranks: pd.DataFrame, all_scans: pd.DataFrame, accepted_ids,
                   gallery_expression: str | None, groups: dict[str, pd.Series]
                   ) -> dict[str, Any]:
    """Identification and failure to acquire within each protocol group (`protocol_groups`).

    For each group label (scans with an empty label are left out): ``n_scans`` and
    ``n_rejected`` (all scans of the label), ``failure_to_acquire``, ``n_probes`` (the
    probes of `protocol_probes` with that label), ``rank1`` (accepted probes of the label
    found at rank 1 / accepted probes of the label, NaN without any) and
    ``rank1_rejected_as_misses`` (found at rank 1 / all its probes).

    Parameters
    ----------
    ranks : DataFrame
        ``scan_id``, ``rank`` of every accepted probe.
    all_scans : DataFrame
    accepted_ids : iterable of str
    gallery_expression : str or None
    groups : dict
        Name -> Series of labels by scan id.

    Returns
    -------
    dict
        ``"by_<name>"`` -> label -> rates, labels in sorted order (``yaw`` bins by their
        lower edge); plain Python types.
    """
    accepted = set(map(str, accepted_ids))
    probes = protocol_probes(all_scans, gallery_expression)
    rank_of = dict(zip(ranks["scan_id"].astype(str), ranks["rank"].to_numpy()))
    out: dict[str, Any] = {}
    for name, labels in groups.items():
        table: dict[str, Any] = {}
        present = [x for x in dict.fromkeys(labels.to_numpy()) if x]
        present.sort(key=lambda x: (float(x.split("-")[0].rstrip("+")), x) if name == "yaw"
                     else (0.0, x))
        for label in present:
            members = labels.index[labels.to_numpy() == label].astype(str)
            n_rejected = int(sum(m not in accepted for m in members))
            mine = [m for m in members if m in probes]
            ranked = [rank_of[m] for m in mine if m in rank_of]
            hits = int(sum(int(r) == 1 for r in ranked))
            table[label] = {
                "n_scans": int(len(members)), "n_rejected": n_rejected,
                "failure_to_acquire": float(n_rejected / len(members)),
                "n_probes": int(len(mine)),
                "rank1": float(hits / len(ranked)) if ranked else float("nan"),
                "rank1_rejected_as_misses": float(hits / len(mine)) if mine else float("nan"),
            }
        out[f"by_{name}"] = table
    return out


def rates_with_rejections(summary: dict[str, Any], ranks: pd.DataFrame,
                          all_scans: pd.DataFrame, accepted_ids,
                          gallery_expression: str | None = "neutral",
                          roc: pd.DataFrame | None = None,
                          far_target: float = 0.001) -> dict[str, Any]:
    """Failure to acquire, and the rates with rejected scans counted as misses.

    The rates of `evaluate` are over the accepted scans only. ISO/IEC 19795-1 counts a scan
    that no step could process (a failure to acquire) as an error instead:

    - ``failure_to_acquire`` = rejected scans / all scans;
    - identification: the probes are those of the protocol on *all* scans (the gallery chosen
      by `choose_gallery` on the full table; every scan when `gallery_expression` is None, as
      against Karcher means); ``rank1_rejected_as_misses`` = accepted probes of that protocol
      found at rank 1 / all its probes, so a rejected probe, and a probe whose gallery scan
      was rejected, is a miss;
    - verification (with `roc`): a genuine pair with a rejected scan is never accepted and an
      impostor pair with one is never falsely accepted, so at every threshold
      ``VR_all = VR * n_genuine / n_genuine_all`` and ``FAR_all = FAR * n_impostor /
      n_impostor_all``; ``eer_rejected_as_misses`` and ``vr_at_far_<t>_rejected_as_misses``
      are read on that ROC.

    Parameters
    ----------
    summary : dict
        `evaluate`'s summary (or one with ``n_genuine``, ``n_impostor``) over accepted scans.
    ranks : DataFrame
        ``scan_id``, ``rank`` of every accepted probe.
    all_scans : DataFrame
        The full scan table (``scan_id``, ``subject``, ``expression``), rejected scans included.
    accepted_ids : iterable of str
    gallery_expression : str or None
    roc : DataFrame, optional
        ``far``, ``vr`` over accepted scans.
    far_target : float

    Returns
    -------
    dict
        ``n_scans_total``, ``n_rejected``, ``failure_to_acquire``, ``n_probes_total``,
        ``rank1_rejected_as_misses``, and with `roc` ``n_genuine_total``,
        ``n_impostor_total``, ``eer_rejected_as_misses``,
        ``vr_at_far_<t>_rejected_as_misses``; plain Python types.
    """
    all_scans = all_scans.reset_index(drop=True)
    accepted = set(map(str, accepted_ids))
    ids = all_scans["scan_id"].astype(str)
    unknown = sorted(accepted - set(ids))
    if unknown:
        raise RecognitionError(f"rates_with_rejections: accepted scans {unknown[:5]} are not "
                               f"in the scan table")
    n_total = len(all_scans)
    n_rejected = n_total - len(accepted)
    probes = protocol_probes(all_scans, gallery_expression)
    hits = int(((ranks["rank"].to_numpy() == 1)
                & ranks["scan_id"].astype(str).isin(probes).to_numpy()).sum())
    out: dict[str, Any] = {
        "n_scans_total": int(n_total), "n_rejected": int(n_rejected),
        "failure_to_acquire": float(n_rejected / n_total) if n_total else 0.0,
        "n_probes_total": int(len(probes)),
        "rank1_rejected_as_misses": float(hits / len(probes)) if probes else float("nan"),
    }
    if roc is not None:
        sizes = all_scans["subject"].astype(str).value_counts().to_numpy()
        n_genuine_all = int((sizes * (sizes - 1) // 2).sum())
        n_impostor_all = int(n_total * (n_total - 1) // 2 - n_genuine_all)
        # the polyline is closed at (1, 1): a system that accepts every claim, even one
        # without a usable scan
        scaled = pd.DataFrame({
            "far": np.r_[roc["far"].to_numpy() * (summary["n_impostor"] / n_impostor_all
                                                  if n_impostor_all else 0.0), 1.0],
            "vr": np.r_[roc["vr"].to_numpy() * (summary["n_genuine"] / n_genuine_all
                                                if n_genuine_all else 0.0), 1.0]})
        out.update({"n_genuine_total": n_genuine_all, "n_impostor_total": n_impostor_all,
                    "eer_rejected_as_misses": equal_error_rate(scaled),
                    f"vr_at_far_{far_target:g}_rejected_as_misses": vr_at_far(scaled, far_target)})
    return out


# --------------------------------------------------------------------------- a run's summary

#: Protocol of the karcher method (every scan against every subject's Karcher mean).
KARCHER_PROTOCOL = ("every scan against every subject's Karcher mean; its own subject's mean "
                    "computed without it")


def fusion_rule(metric_doc: dict | None) -> dict[str, Any] | None:
    """The fusion of ``fitted`` and ``icp`` that a metric file prescribes, or None.

    A metric file fitted with ICP training pairs holds ``fusion`` (z-normalisation statistics
    and the weights fitted on training pairs, see `facegeo.eval.metric_learning.fit_fusion`); an older file
    holds only ``impostor_stats`` and ``icp_impostor_stats``, which give the plain sum of the
    two z-scores (docs/method.md section 7).

    Returns
    -------
    dict or None
        ``stats`` ([(mean, std)] for fitted, icp), ``weights`` ([w_fitted, w_icp]),
        ``protocol`` (a sentence), ``record`` (what summary.json reports); None when the file
        has no statistics for both scores.
    """
    if not metric_doc:
        return None
    fus = metric_doc.get("fusion")
    if isinstance(fus, dict) and fus.get("stats") and fus.get("weights"):
        stats = [(float(m), float(s)) for m, s in fus["stats"]]
        weights = [float(w) for w in fus["weights"]]
        return {"stats": stats, "weights": weights,
                "protocol": ("w_fitted z_fitted + w_icp z_icp: each distance z-normalised by "
                             "its mean and standard deviation over training impostor pairs, "
                             "the weights fitted on training pairs (" + str(fus.get(
                                 "criterion", "see the metric file")) + ")"),
                "record": {**{k: fus[k] for k in ("scores", "stats", "weights", "criterion")
                              if k in fus},
                           # the training pairs the weights were fitted on, named apart from
                           # the evaluated pairs' n_genuine / n_impostor
                           **{f"{k}_training": fus[k] for k in ("n_genuine", "n_impostor")
                              if k in fus}}}
    fit_stats = metric_doc.get("impostor_stats")
    icp_stats = metric_doc.get("icp_impostor_stats")
    if not (fit_stats and icp_stats):
        return None
    stats = [(float(fit_stats["mean"]), float(fit_stats["std"])),
             (float(icp_stats["mean"]), float(icp_stats["std"]))]
    return {"stats": stats, "weights": [1.0, 1.0],
            "protocol": "fitted + icp, each z-normalised by the mean and standard deviation of "
                        "its distances over training impostor pairs",
            "record": {"normalisation": {
                "fitted": {k: fit_stats[k] for k in ("mean", "std", "n_pairs") if k in fit_stats},
                "icp": {k: icp_stats[k] for k in ("mean", "std", "n_pairs") if k in icp_stats}}}}


def radial_fusions(metric_doc: dict | None, radial_doc: dict | None) -> list[dict[str, Any]]:
    """The fusions of the radial-curve distance with the level-curve one (and ICP) that a
    run's two metric files allow (`summarise`'s ``fusions``).

    ``fusion_radial`` is ``z_fitted + z_radial_fitted``, ``fusion_all`` adds ``z_icp``: each
    distance z-normalised by its mean and standard deviation over training impostor pairs
    (the level metric file's `fusion_rule` statistics for fitted and icp, the radial file's
    ``impostor_stats`` for radial_fitted), equal weights (nothing fitted on the fused scores,
    so no training pair is used twice).

    Returns
    -------
    list of dict
        Empty when either file lacks the statistics.
    """
    rule = fusion_rule(metric_doc)
    stats = (radial_doc or {}).get("impostor_stats", {}).get("radial_fitted")
    if rule is None or not stats:
        return []
    radial = (float(stats["mean"]), float(stats["std"]))
    fitted, icp = rule["stats"]
    plain = ("each distance z-normalised by its mean and standard deviation over training "
             "impostor pairs, summed with equal weights")
    return [
        {"name": "fusion_radial", "methods": ["fitted", "radial_fitted"],
         "stats": [fitted, radial], "weights": [1.0, 1.0],
         "protocol": "z_fitted + z_radial_fitted: " + plain},
        {"name": "fusion_all", "methods": ["fitted", "radial_fitted", "icp"],
         "stats": [fitted, radial, icp], "weights": [1.0, 1.0, 1.0],
         "protocol": "z_fitted + z_radial_fitted + z_icp: " + plain},
    ]


def summarise(matrices: dict[str, tuple[np.ndarray, pd.DataFrame, str]], scans: pd.DataFrame,
              all_scans: pd.DataFrame | None = None, *, gallery_expression: str = "neutral",
              far_target: float = 0.001, metric_doc: dict | None = None,
              metric_file: str | None = None, karcher: pd.DataFrame | None = None,
              karcher_source: str = "karcher distances", rows_per_chunk: int = ROWS_PER_CHUNK,
              fusions: Sequence[Mapping[str, Any]] = ()
              ) -> tuple[dict[str, Any], pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    """Every recognition method of a run: the content of summary.json and its tables.

    Methods, in this order: one per matrix (``paper``, ``fitted``, ``icp`` ... as given),
    ``fusion`` (``fitted`` and ``icp`` under the metric file's `fusion_rule`, when the file
    and both matrices are there), ``karcher`` (identification against Karcher means, when
    `karcher` is given). Each has `evaluate`'s rates over the accepted scans and
    `rates_with_rejections`' rates over all scans; where the scan table has ``yaw`` or
    ``mouth`` labels, `rates_by_group`'s ``by_yaw`` and ``by_mouth``; ``fitted`` also names
    its metric file.

    Parameters
    ----------
    matrices : dict
        method -> ``(distances (n, n), its scan table, source)``; ``source`` (a file name)
        names the matrix in errors. ``distances`` in memory, or read by bands of rows (the
        Zarr array of a matrix store): then no matrix, fused or not, is held whole.
    scans : DataFrame
        The accepted scans (``scan_id``, ``subject``, ``expression``), in matrix order.
    all_scans : DataFrame, optional
        Every scan, rejected ones included (default: `scans`).
    gallery_expression : str
    far_target : float
    metric_doc : dict, optional
        The parsed metric file of the ``fitted`` method.
    metric_file : str, optional
        Its path, reported.
    karcher : DataFrame, optional
        ``scan_id``, ``subject`` and one column per subject: each scan's distance to every
        subject's Karcher mean (its own subject's without it).
    karcher_source : str
        Names `karcher` in errors.
    rows_per_chunk : int
        Rows read at a time from a matrix not in memory.
    fusions : sequence of mappings
        Further score-level fusions, evaluated after ``fusion``: each ``name``, ``methods``
        (matrices of `matrices`), ``stats`` (one (mean, std) per method), ``weights`` and
        ``protocol``; one whose methods are not all in `matrices` is skipped.

    Returns
    -------
    summary : dict
        method -> rates (JSON-ready; no provenance record, see
        `facegeo.workflow.provenance.with_provenance`).
    cmc, roc, ranks : DataFrame
        Every method's CMC (``method, rank, rate``), ROC (``method, threshold, far, vr``) and
        probe ranks (``method, scan_id, subject, rank``).

    Raises
    ------
    ScanOrderError
        A matrix's scans are not the accepted scans in their order (names the source).
    RecognitionError
        Inconsistent inputs.
    """
    scans = scans.reset_index(drop=True)
    all_scans = scans if all_scans is None else all_scans.reset_index(drop=True)
    accepted_ids = scans["scan_id"].astype(str).tolist()
    groups = protocol_groups(all_scans)
    summary: dict[str, Any] = {}
    cmcs, rocs, ranks = [], [], []
    totals: dict[str, np.ndarray] = {}

    def add(method, matrix, extra=None):
        s, cmc, roc, rank = evaluate(matrix, scans, gallery_expression, far_target,
                                     rows_per_chunk)
        clash = sorted(set(extra or {}) & set(s))
        if clash:
            raise RecognitionError(f"summarise: the {method} record would overwrite the "
                                   f"evaluated {clash}")
        s.update(extra or {})
        s.update(rates_with_rejections(s, rank, all_scans, accepted_ids, gallery_expression,
                                       roc, far_target))
        s.update(rates_by_group(rank, all_scans, accepted_ids, gallery_expression, groups))
        summary[method] = s
        cmcs.append(cmc.assign(method=method))
        rocs.append(roc.assign(method=method))
        ranks.append(rank.assign(method=method))

    for method, (matrix, mscans, source) in matrices.items():
        got = pd.DataFrame(mscans)["scan_id"].astype(str).tolist()
        if got != accepted_ids:
            first = next((k for k, (a, b) in enumerate(zip(got, accepted_ids)) if a != b),
                         min(len(got), len(accepted_ids)))
            raise ScanOrderError(
                f"{source}: the {method} matrix lists {len(got)} scans in another order than "
                f"the {len(accepted_ids)} accepted scans (first difference at position "
                f"{first})")
        totals[method] = np.asarray(matrix, dtype=np.float64) if _in_memory(matrix) \
            else matrix
        add(method, totals[method])
    if metric_doc is not None and "fitted" in summary:
        summary["fitted"]["metric"] = {"file": None if metric_file is None else str(metric_file),
                                       "training": metric_doc.get("training"),
                                       "lambda": metric_doc.get("lambda")}
        rule = fusion_rule(metric_doc)
        if rule is not None and "icp" in totals:
            inputs = [totals["fitted"], totals["icp"]]
            fused = (fuse if all(_in_memory(m) for m in inputs) else FusedMatrix)(
                inputs, rule["stats"], rule["weights"])
            add("fusion", fused, {"protocol": rule["protocol"], **rule["record"]})
    for extra in fusions:
        if not all(m in totals for m in extra["methods"]):
            continue
        if extra["name"] in summary:
            raise RecognitionError(f"summarise: fusion {extra['name']!r} would overwrite a "
                                   f"method of that name")
        inputs = [totals[m] for m in extra["methods"]]
        fused = (fuse if all(_in_memory(m) for m in inputs) else FusedMatrix)(
            inputs, [tuple(map(float, st)) for st in extra["stats"]],
            [float(w) for w in extra["weights"]])
        add(extra["name"], fused, {"protocol": extra["protocol"],
                                   "methods": list(extra["methods"]),
                                   "stats": [list(map(float, st)) for st in extra["stats"]],
                                   "weights": [float(w) for w in extra["weights"]]})
    if karcher is not None:
        table = pd.DataFrame(karcher)
        missing = [c for c in ("scan_id", "subject") if c not in table.columns]
        if missing:
            raise RecognitionError(f"{karcher_source}: missing columns {missing}")
        subjects = [c for c in table.columns if c not in ("scan_id", "subject")]
        out = identification_against_means(table[subjects].to_numpy(dtype=np.float64),
                                           table["subject"].astype(str), subjects,
                                           probe_ids=table["scan_id"].astype(str))
        summary["karcher"] = {
            "rank1": out["rank1"],
            "rank1_by_expression": rank1_by_expression(out["ranks"], scans),
            "n_gallery": out["n_gallery"], "n_probes": out["n_probes"],
            "metric": "fitted" if metric_doc is not None else "paper",
            "protocol": KARCHER_PROTOCOL,
            **rates_with_rejections(out, out["ranks"], all_scans, accepted_ids, None),
            **rates_by_group(out["ranks"], all_scans, accepted_ids, None, groups)}
        cmcs.append(out["cmc"].assign(method="karcher"))
        ranks.append(out["ranks"].assign(method="karcher"))
    if not summary:
        raise RecognitionError("summarise: no method to evaluate (no matrix, no karcher "
                               "distances)")
    cmc = pd.concat(cmcs)[["method", "rank", "rate"]] if cmcs else pd.DataFrame(
        columns=["method", "rank", "rate"])
    roc = pd.concat(rocs)[["method", "threshold", "far", "vr"]] if rocs else pd.DataFrame(
        columns=["method", "threshold", "far", "vr"])
    rank = pd.concat(ranks)[["method", "scan_id", "subject", "rank"]]
    return summary, cmc, roc, rank
