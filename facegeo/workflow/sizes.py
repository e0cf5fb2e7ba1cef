"""How the workflow splits its work into jobs: the per-job sizes that ``auto`` stands for.

Six config keys set how much work one job does: ``scans_per_job`` (a batch of scans of the
per-scan stages, frames and curves), ``distance.block_size`` (rows and columns of a block of
the face-space distance matrices), ``baseline.block_size`` (of the ICP matrix),
``baseline.registered.scans_per_job`` (scans a registration job registers),
``distance.refine_pairs`` (exact distances per chunk in mode refine) and
``karcher.subjects_per_job`` (subjects whose Karcher means, and apart from them whose
leave-one-out means, one job computes). None changes a result; each changes the number of
jobs. A number fixes the size; ``auto`` (the default) lets `job_sizes` choose it from the
number of scans n (and subjects) of the data set (the scan table, known after the ``data``
checkpoint, before any per-scan job).

The rule (`auto_jobs`): a stage whose work costs W CPU seconds in all runs in
``ceil(W / TARGET_JOB_CPU_S)`` jobs, at most the stage's cap (`MAX_BATCHES` batches,
`MAX_RANGES` row ranges of a matrix, so at most ``MAX_RANGES (MAX_RANGES + 1) / 2`` blocks;
`MAX_BATCHES` refine chunks): a job then does a few minutes of work, against about
`JOB_START_CPU_S` of start-up, and the job count stays bounded however large the data set
(`job_counts`). Where W is small, the stage still gets up to `MIN_JOBS` jobs (for the cores
of a small machine), but never jobs of less than `MIN_JOB_CPU_S` each: a data set of a
handful of scans runs each stage in one job. W is n times the measured cost of a scan, or
the n (n + 1) / 2 pairs of the upper triangle times the measured cost of a pair, or, for
the Karcher means, the faces averaged times the measured cost of a face (the n scans once
for the subjects' means; each scan in the m - 1 leave-one-out means of its subject's other
scans, m = n / subjects on average). The costs below are measured at the default config's
sizes; see docs/benchmarks.md.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

__all__ = ["JOB_START_CPU_S", "TARGET_JOB_CPU_S", "MIN_JOB_CPU_S", "MIN_JOBS", "MAX_BATCHES",
           "MAX_RANGES", "SCAN_CPU_S", "DISTANCE_PAIR_CPU_S", "ICP_PAIR_CPU_S",
           "REGISTER_SCAN_CPU_S", "KARCHER_FACE_CPU_S", "SIZE_KEYS", "JobSizes", "auto_jobs", "job_sizes",
           "job_counts", "train_frame_batches", "PAIRS_CSV_MAX_SCANS", "writes_pairs_csv"]

#: Largest data set (scans) whose every-pair CSV tables are written with ``pairs_csv: auto``:
#: 2,000 scans are 2.0 million pairs, a table of about 280 MB and 45 s of CPU; at FRGC's
#: 4,000 scans 8 million pairs, 1.1 GB and 3 minutes a table, three tables a run
#: (docs/benchmarks.md, "The every-pair table at scale"). The Zarr stores hold every pair.
PAIRS_CSV_MAX_SCANS = 2000

#: CPU seconds of a job's start-up (interpreter, numpy, scipy, the Snakemake script
#: preamble): about 2 s (facegeo.workflow.jobs).
JOB_START_CPU_S = 2.0
#: The work `auto` aims at per job, CPU seconds: three minutes, 90 times the start-up.
TARGET_JOB_CPU_S = 180.0
#: No job of a stage split for the cores does less work than this, CPU seconds (five times
#: the start-up).
MIN_JOB_CPU_S = 10.0
#: Jobs a stage is split into at least, where each still does `MIN_JOB_CPU_S` of work.
MIN_JOBS = 4
#: Most batches of a per-scan stage (and registration batches, refine chunks).
MAX_BATCHES = 64
#: Most row (and column) ranges of a matrix: at most 136 blocks.
MAX_RANGES = 16

#: CPU seconds per scan of the frames stage (pre-processing 0.63 s, nose tip, frame and surface
#: distance 0.63 s on 10.4k-vertex ICT-FaceKit scans: docs/benchmarks.md, "Per-scan stages");
#: the curves stage (0.09 s a scan) shares its batches.
SCAN_CPU_S = 1.3
#: CPU seconds per face pair of the geodesic distance at K = 20, N = 100, T = 20 (the full
#: 60-face matrix, 1,770 pairs, in 28.9 s: docs/benchmarks.md, "Curve geodesics").
DISTANCE_PAIR_CPU_S = 0.016
#: CPU seconds per ICP pair (both directions), by ``baseline.init`` (synthetic scans of 18.8k
#: vertices: docs/benchmarks.md, "ICP baseline").
ICP_PAIR_CPU_S = {"canonical": 0.23, "pca": 1.22}
#: CPU seconds of registering one scan to the reference (mode registered: about a tenth of a
#: second, docs/benchmarks.md, "Registered baseline").
REGISTER_SCAN_CPU_S = 0.1

#: CPU seconds per face of a Karcher mean at K = 20, N = 100, T = 20 (all its iterations): the
#: default run's per-subject jobs, 6 subjects of 6 scans, less `JOB_START_CPU_S` a job:
#: mean_subject 16.3 s over 36 faces (0.12 s), mean_loo 30.1 s over 6 x 6 means of 5 faces
#: (0.10 s) (docs/benchmarks.md, "Per rule, default"); the larger one.
KARCHER_FACE_CPU_S = 0.12

#: The job-size keys (config key paths) and the `JobSizes` fields each sets.
SIZE_KEYS = {("scans_per_job",): ("scans_per_job",),
             ("distance", "block_size"): ("distance_block",),
             ("baseline", "block_size"): ("baseline_block",),
             ("baseline", "registered", "scans_per_job"): ("register_scans",),
             ("distance", "refine_pairs"): ("refine_pairs",),
             ("karcher", "subjects_per_job"): ("mean_subjects", "loo_subjects")}


@dataclasses.dataclass(frozen=True)
class JobSizes:
    """The per-job sizes of a run (each >= 1).

    Attributes
    ----------
    scans_per_job : int
        Scans per batch of the frames and curves stages.
    distance_block : int
        Rows (and columns) per block of the face-space distance matrices.
    baseline_block : int
        Rows (and columns) per block of the ICP matrix (``baseline.mode`` pairwise).
    register_scans : int
        Scans per registration job (``baseline.mode`` registered).
    refine_pairs : int
        Most pairs per chunk of exact distances (``distance.mode`` refine).
    mean_subjects : int
        Subjects per job of the subjects' Karcher means (rule mean_subject).
    loo_subjects : int
        Subjects per job of the leave-one-out means (rule mean_loo).
    """

    scans_per_job: int
    distance_block: int
    baseline_block: int
    register_scans: int
    refine_pairs: int
    mean_subjects: int
    loo_subjects: int


def auto_jobs(work_cpu_s: float, cap: int) -> int:
    """The number of jobs for a stage of `work_cpu_s` CPU seconds in all.

    ``ceil(work / TARGET_JOB_CPU_S)``, at least ``min(MIN_JOBS, floor(work /
    MIN_JOB_CPU_S))``, at most `cap`, and at least 1.

    Parameters
    ----------
    work_cpu_s : float >= 0
        The stage's CPU seconds, start-up excluded.
    cap : int >= 1
        The stage's most jobs.
    """
    work = max(0.0, float(work_cpu_s))
    jobs = math.ceil(work / TARGET_JOB_CPU_S)
    jobs = max(jobs, min(MIN_JOBS, math.floor(work / MIN_JOB_CPU_S)))
    return max(1, min(int(cap), jobs))


def _batch_size(n: int, cost: float) -> int:
    """Items per batch when n items of `cost` CPU seconds each are split by `auto_jobs`."""
    jobs = auto_jobs(n * cost, MAX_BATCHES)
    return max(1, math.ceil(n / jobs))


def _subject_batch_size(subjects: int, work_cpu_s: float) -> int:
    """Subjects per batch when `subjects` subjects of `work_cpu_s` CPU seconds in all are
    split by `auto_jobs`."""
    jobs = auto_jobs(work_cpu_s, MAX_BATCHES)
    return max(1, math.ceil(subjects / jobs))


def _block_size(n: int, pair_cost: float) -> int:
    """Rows per block of an (n, n) matrix of `pair_cost` CPU seconds a pair: the largest
    number of row ranges k whose k (k + 1) / 2 blocks `auto_jobs` allows, at most
    `MAX_RANGES`."""
    pairs = n * (n + 1) / 2
    jobs = auto_jobs(pairs * pair_cost, MAX_RANGES * (MAX_RANGES + 1) // 2)
    ranges = max(1, int((math.isqrt(8 * jobs + 1) - 1) // 2))  # k (k + 1) / 2 <= jobs
    return max(1, math.ceil(n / min(ranges, MAX_RANGES)))


def _get(config: Mapping, keys: tuple[str, ...]) -> Any:
    value: Any = config
    for key in keys:
        value = (value or {}).get(key, "auto") if isinstance(value, Mapping) else "auto"
    return value


def job_sizes(config: Mapping, n_scans: int, n_subjects: int | None = None) -> JobSizes:
    """The per-job sizes of a run: each key of `SIZE_KEYS` as the config fixes it, or, where
    it is ``auto`` (or absent), chosen from the data set's size by `auto_jobs`.

    Parameters
    ----------
    config : mapping
        The run's config (``baseline.init`` chooses the ICP pair cost).
    n_scans : int >= 0
        Scans of the data set (the scan table, rejected scans included: one rejection does
        not change the split).
    n_subjects : int >= 0, optional
        Subjects of the data set (of the same table); default `n_scans` (a scan a subject).

    Returns
    -------
    JobSizes
    """
    n = max(1, int(n_scans))
    subjects = max(1, min(n, int(n if n_subjects is None else n_subjects)))
    init = _get(config, ("baseline", "init"))
    icp_cost = ICP_PAIR_CPU_S.get(init, ICP_PAIR_CPU_S["canonical"])
    chosen = {
        "scans_per_job": _batch_size(n, SCAN_CPU_S),
        "distance_block": _block_size(n, DISTANCE_PAIR_CPU_S),
        "baseline_block": _block_size(n, icp_cost),
        "register_scans": _batch_size(n, REGISTER_SCAN_CPU_S),
        # every pair refined at worst: chunks of TARGET_JOB_CPU_S, at most MAX_BATCHES
        "refine_pairs": max(math.ceil(TARGET_JOB_CPU_S / DISTANCE_PAIR_CPU_S),
                            math.ceil(n * (n - 1) / 2 / MAX_BATCHES)),
        # each scan in its subject's mean, and in the m - 1 leave-one-out means of its
        # subject's other scans (m = n / subjects)
        "mean_subjects": _subject_batch_size(subjects, n * KARCHER_FACE_CPU_S),
        "loo_subjects": _subject_batch_size(subjects,
                                            n * (n / subjects - 1) * KARCHER_FACE_CPU_S),
    }
    for keys, fields in SIZE_KEYS.items():
        value = _get(config, keys)
        if value != "auto":
            chosen.update(dict.fromkeys(fields, int(value)))
    return JobSizes(**chosen)


def job_counts(config: Mapping, n_scans: int, n_subjects: int | None = None) -> dict[str, int]:
    """The jobs of each sized stage of a run over `n_scans` scans of `n_subjects` subjects
    (default: a scan a subject), as the workflow makes them (`facegeo.workflow.jobs.batches`
    and `facegeo.workflow.jobs.blocks` at `job_sizes`), for every scan accepted, the scans
    dealt evenly to the subjects, and both distance matrices (the paper's and the fitted
    one): ``frames``, ``curves``, ``distance_block``, ``distance_block_fitted``,
    ``baseline_block`` (mode pairwise), ``baseline_register`` (mode registered),
    ``mean_subject`` and ``mean_loo`` (the Karcher means), ``karcher_batch`` (the scans of
    each batch of leave-one-out means against every subject's mean).
    """
    from facegeo.workflow.jobs import blocks

    n = max(0, int(n_scans))
    s = min(n, max(0, int(n if n_subjects is None else n_subjects)))
    sizes = job_sizes(config, n, s)
    batches = max(1, math.ceil(n / sizes.scans_per_job))
    loo = min(s, n - s)   # subjects with 2 or more scans, the scans dealt evenly
    out = {"frames": batches, "curves": batches,
           "distance_block": len(blocks(n, sizes.distance_block)),
           "distance_block_fitted": len(blocks(n, sizes.distance_block)),
           "mean_subject": max(1, math.ceil(s / sizes.mean_subjects)),
           "mean_loo": max(1, math.ceil(loo / sizes.loo_subjects))}
    out["karcher_batch"] = out["mean_loo"]   # each batch of leave-one-out means to the means
    if _get(config, ("baseline", "mode")) == "registered":
        out["baseline_register"] = max(1, math.ceil(n / sizes.register_scans))
    else:
        out["baseline_block"] = len(blocks(n, sizes.baseline_block))
    return out


def train_frame_batches(config: Mapping, n_train_scans: int | None) -> int:
    """Batches of the fitted metric's training scans through pre-processing and the frame
    (rule ``metric_train_frames``): their number at the run's ``scans_per_job`` (``auto``:
    chosen for the training set's size, as for the evaluated set), at least 1.

    Parameters
    ----------
    config : mapping
        The run's config.
    n_train_scans : int or None
        Scans of the training set as its config gives them
        (`facegeo.workflow.config.dataset_scans`); None (unknown): one batch.
    """
    if n_train_scans is None:
        return 1
    n = max(1, int(n_train_scans))
    return max(1, math.ceil(n / job_sizes(config, n).scans_per_job))


def writes_pairs_csv(setting: bool | str, n_scans: int | None) -> bool:
    """Whether the gather jobs write the every-pair CSV tables beside the matrix stores
    (config ``pairs_csv``).

    Parameters
    ----------
    setting : bool or "auto"
        ``auto``: for data sets of at most `PAIRS_CSV_MAX_SCANS` scans.
    n_scans : int or None
        Scans of the evaluated data set (`facegeo.workflow.config.dataset_scans`); None
        (unknown before the data is read): written.
    """
    if setting == "auto":
        return n_scans is None or int(n_scans) <= PAIRS_CSV_MAX_SCANS
    return bool(setting)
