"""How the workflow's jobs share the cores: rule priorities and thread counts.

Snakemake's local scheduler starts, whenever cores are free, the ready jobs ranked by
(priority, size of their temporary inputs, size of their inputs), and never holds cores back
for a job that needs more than are free. Without priorities the jobs with the largest inputs
go first: the ICP blocks (whose inputs, every frames batch and the scan table, are a superset
of ``max_level``'s) all run before ``max_level``, and the chain that the Karcher means and the
fitted distances wait on (``max_level`` -> ``metric_train_faces`` -> ``metric_fit``) starts
only after them. `PRIORITY` starts that chain as soon as it is ready, and the ICP blocks fill
the cores beside it. A job with as many threads as the machine has cores starts only once no
single-threaded job is running, that is after all of them: `shared_threads` gives a
multi-threaded job (the lower bounds of ``distance.mode: refine``) at most half of the cores,
so that it runs beside the others.

The fitted metric's training scans go through pre-processing and the frame in batches
(``metric_train_frames``) that need no ``max_level``: they start with the evaluated scans'
frames, and their ICP statistics (``metric_train_icp``) follow at once, so that once
``max_level`` is known only the training scans' curves (a fraction of a second a scan) stand
between it and the fit. After the curves, the jobs rank by the longest chain they start
towards the recognition step and the report: the accepted-scans checkpoint and the faces store
first (every pairwise and mean job waits on them), then the chain of the subjects' Karcher
means (``mean_subject`` -> ``mean_all``; each batch of leave-one-out means -> its
``karcher_batch`` -> ``karcher_distances``), then the distance blocks,
the leave-one-out means and the gathers, then the longest figure job, then the ICP blocks
(whose only successor is their gather); the other figures and the report last. Without this,
ties go to the jobs with the largest inputs (the ICP blocks and the figures), and the
accepted-scans checkpoint waits behind them while everything else waits on it. ``kernels`` (the numba warm-up,
`facegeo.workflow.jobs.warm_kernels`) goes first of all, beside the data set's generation, so
that the jobs after it load the kernels instead of compiling them. None of this changes a
result: only the order of jobs and the threads of a job.
"""

from __future__ import annotations

__all__ = ["PRIORITY", "shared_threads"]

#: Rule -> Snakemake priority (rules not listed: 0).
PRIORITY = {
    "kernels": 100,
    "data": 90,
    "metric_train_data": 90,
    "max_level": 50,
    "metric_train_faces": 50,
    "metric_train_icp": 50,
    "metric_fit": 50,
    "curves": 45,
    "accepted": 45,
    "gather_faces": 45,
    "frames": 40,
    "metric_train_frames": 40,
    "mean_subject": 30,
    "mean_all": 30,
    "karcher_batch": 30,
    "karcher_distances": 30,
    "mean_loo": 20,
    "distance_block": 20,
    "distance_block_fitted": 20,
    "distance_gather": 20,
    "distance_gather_fitted": 20,
    "baseline_gather": 20,
    "radial_curves": 40,
    "radial_gather": 40,
    "radial_train_faces": 40,
    "radial_model": 40,
    "radial_metric_fit": 40,
    "radial_block": 15,
    "radial_matrix": 15,
    "recognition": 20,
    "figure_faces": 15,
    "baseline_block": 10,
}


def shared_threads(wanted: int, cores: int | None) -> int:
    """Threads of a multi-threaded job: `wanted`, at most half of `cores` (at least 1).

    Parameters
    ----------
    wanted : int >= 1
        What the job can use.
    cores : int or None
        The run's ``--cores``; None (a cluster, where each job gets its own cores): `wanted`.
    """
    wanted = max(1, int(wanted))
    if cores is None:
        return wanted
    return max(1, min(wanted, int(cores) // 2))
