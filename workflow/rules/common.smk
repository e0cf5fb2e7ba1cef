# The wiring shared by the rules: config validation, the stage plan, the scan tables, and the
# input and params functions. What they compute lives in the package (batches and blocks:
# facegeo.workflow.jobs; a scan's manifest options: facegeo.data.manifest; which scans the
# figures show: facegeo.viz.selection; captions: workflow/report/<figure>.rst).
#
# Stages and their folders (facegeo.workflow.config.stage_plan). A run computes one or more
# combinations of the config (a plain run: one; a sweep: one per combination of the swept
# values). The outputs of each rule lie below a root wildcard naming its stage's folder.
#   {fr}  frames: data, pre-processing, nose tip, frame, surface distance (per scan, batched)
#   {cr}  curves: L, the curves (per scan, batched), accepted scans, results/faces.zarr
#   {ir}  ICP blocks over every scan of the data set
#   {rr}  the combination's own outputs: distances, fitted metric, means, recognition,
#         figures, report
# In a plain run all four are `results`, the one layout of the README. In a sweep the shared
# stages write to results/sweep/stages/<stage>-<hash of the keys they depend on>, so
# combinations that agree on a stage's keys share its outputs, in one DAG; each combination's
# own outputs go to results/sweep/<key~value/...>.
#
# The scan table is known only once the `data` checkpoint has run (generated data sets are
# written by it; a user's manifest is validated and normalised by it), so every input
# function that needs scan ids goes through `scans()`, which asks the checkpoint.

import os
import re

import numpy as np
import pandas as pd
from snakemake.utils import validate

from facegeo.data import manifest as fgmanifest
from facegeo.viz import selection as fgselection
from facegeo.viz.report import read_caption
from facegeo.workflow import config as fgconfig
from facegeo.workflow import jobs as fgbatch
from facegeo.workflow import radial as fgradial
from facegeo.workflow import sizes as fgsizes

validate(config, schema="../schemas/config.schema.yaml")
# defaults of the sections backed by library classes (preprocess, curves) come from them
config.update(fgconfig.with_defaults(config))
SCHEMA = fgconfig.load_schema(workflow.source_path("../schemas/config.schema.yaml"))

DATASET = config["dataset"]

# the every-pair CSV tables beside the matrix stores (config pairs_csv; auto: up to
# facegeo.workflow.sizes.PAIRS_CSV_MAX_SCANS scans)
PAIRS_CSV = fgsizes.writes_pairs_csv(
    config["pairs_csv"], fgconfig.dataset_scans(DATASET)
)


def pairs_csv_output(path):
    """The gather rules' ``csv`` output, where the run writes the every-pair tables."""
    return {"csv": path} if PAIRS_CSV else {}


def _check_combination(cfg):
    if (
        cfg["curves"]["min_levels"] is not None
        and cfg["curves"]["min_levels"] > cfg["curves"]["levels"]
    ):
        raise ValueError(
            f"config curves.min_levels = {cfg['curves']['min_levels']} exceeds "
            f"curves.levels = {cfg['curves']['levels']}"
        )


PLAN = fgconfig.stage_plan(config, SCHEMA)
for _c in PLAN:
    _check_combination(_c.config)

# root -> the config of a combination that uses it (all such combinations agree on the keys
# the stage depends on)
FRAMES = {c.roots["frames"]: c.config for c in PLAN}
CURVES = {c.roots["curves"]: c.config for c in PLAN}
ICP = {c.roots["icp"]: c.config for c in PLAN}
RUNS = {c.roots["run"]: c for c in PLAN}
CURVES_FRAMES = {c.roots["curves"]: c.roots["frames"] for c in PLAN}
ICP_FRAMES = {c.roots["icp"]: c.roots["frames"] for c in PLAN}

# The fitted metric of each combination: a given file, or the one fitted on metric.train
# (None: the paper's metric only).
TRAIN = {root: fgconfig.train_dataset(c.config, SCHEMA) for root, c in RUNS.items()}


def metric_file(rr):
    cfg = RUNS[rr].config
    if cfg["distance"]["metric"] is not None:
        return cfg["distance"]["metric"]
    return f"{rr}/metric/fitted.json" if TRAIN[rr] is not None else None


ANY_TRAIN = next((t for t in TRAIN.values() if t is not None), None)
ANY_REFINE = any(c.config["distance"]["mode"] == "refine" for c in PLAN)
# scans that may be denser than pre-processing's floor: a user's folder or range scans (the
# data set or the metric's training set), whose pre-processing decimates first
ANY_DENSE = any(
    fgbatch.may_be_dense(ds)
    for c in PLAN
    for ds in (c.config["dataset"], c.config["metric"]["train"])
)
ANY_METRIC = any(metric_file(rr) is not None for rr in RUNS)
# runs that use the elastic metric: radial curves, or the level curves under it
ANY_RADIAL = any(
    c.config["radial"]["enabled"] or "elastic" in c.config["distance"]["curve_metrics"]
    for c in PLAN
)


def _alternatives(values):
    return "|".join(re.escape(v) for v in sorted(set(values), key=len, reverse=True))


# Scan ids and subject labels become file names and wildcard values; facegeo.data.manifest allows
# exactly these scan ids, and the data rule rejects subject labels outside this pattern.
ID_PATTERN = fgmanifest.SCAN_ID_PATTERN.pattern


wildcard_constraints:
    fr=_alternatives(FRAMES),
    cr=_alternatives(CURVES),
    ir=_alternatives(ICP),
    rr=_alternatives(RUNS),
    scan=ID_PATTERN,
    subject=ID_PATTERN,
    batch="[0-9]+",
    row="[0-9]+",
    col="[0-9]+",


def run_config(wildcards):
    """The full config of the combination whose outputs the job writes ({rr})."""
    return RUNS[wildcards.rr].config


def frames_root(wildcards):
    """The frames root of the job: {fr} itself, or the one below its curves, ICP or run root."""
    names = wildcards.keys()
    if "fr" in names:
        return wildcards.fr
    if "cr" in names:
        return CURVES_FRAMES[wildcards.cr]
    if "ir" in names:
        return ICP_FRAMES[wildcards.ir]
    return RUNS[wildcards.rr].roots["frames"]


def curves_root(wildcards):
    return (
        wildcards.cr if "cr" in wildcards.keys() else RUNS[wildcards.rr].roots["curves"]
    )


def icp_root(wildcards):
    return RUNS[wildcards.rr].roots["icp"]


def stage_param(stage, *keys):
    """A params function: the value at `keys` of the job's config for `stage` ("frames",
    "curves", "icp", "run")."""
    tables = {"frames": ("fr", FRAMES), "curves": ("cr", CURVES), "icp": ("ir", ICP)}

    def param(wildcards):
        if stage == "run":
            value = run_config(wildcards)
        else:
            name, table = tables[stage]
            value = table[getattr(wildcards, name)]
        for key in keys:
            value = value[key]
        return value

    param.__name__ = f"param_{stage}_{'_'.join(keys)}"
    return param


# ---------------------------------------------------------------------------- scan tables

_TABLES = {}


def _read_table(path):
    """A scan table (scan_id, subject, expression, path, ...), read once per version of the
    file: input functions call this for every job. (key, table, scan id -> row as a dict,
    subject -> its scan ids sorted), so that a job's input function looks up its scans
    instead of filtering the table (thousands of jobs over thousands of scans)."""
    key = (path, os.stat(path).st_mtime_ns)
    if _TABLES.get(path, (None,))[0] != key:
        table = pd.read_csv(
            path,
            dtype={"scan_id": str, "subject": str, "expression": str, "path": str},
            keep_default_na=False,
        )
        rows = dict(zip(table["scan_id"], table.to_dict("records")))
        members = {}
        for sid, subject in zip(table["scan_id"], table["subject"]):
            members.setdefault(subject, []).append(sid)
        members = {subject: sorted(ids) for subject, ids in members.items()}
        _TABLES[path] = (key, table, rows, members)
    return _TABLES[path]


def scans_path(wildcards):
    return f"{frames_root(wildcards)}/data/scans.csv"


def accepted_path(wildcards):
    return f"{curves_root(wildcards)}/data/accepted.csv"


def _scan_table(wildcards):
    """(key, table, rows, members) of the job's scan table (data checkpoint), not copied."""
    return _read_table(checkpoints.data.get(fr=frames_root(wildcards)).output.scans)


def scans(wildcards):
    """The scan table of the job's frames root (data checkpoint)."""
    return _scan_table(wildcards)[1].copy()


def scan_ids(wildcards):
    return list(_scan_table(wildcards)[2])


def _accepted_table(wildcards):
    """(key, table, rows, members) of the accepted scans (accepted checkpoint), not copied."""
    return _read_table(checkpoints.accepted.get(cr=curves_root(wildcards)).output.scans)


def accepted(wildcards):
    """The scans every step after the curves uses: the scan table without the rejected
    scans, written by the `accepted` checkpoint (<curves root>/data/accepted.csv)."""
    return _accepted_table(wildcards)[1].copy()


def accepted_ids(wildcards):
    return list(_accepted_table(wildcards)[2])


def subjects(wildcards):
    return sorted(_accepted_table(wildcards)[3])


def scan_row(wildcards, scan):
    """The scan's row of the scan table (a dict: column -> value)."""
    path = checkpoints.data.get(fr=frames_root(wildcards)).output.scans
    row = _read_table(path)[2].get(scan)
    if row is None:
        raise ValueError(f"scan {scan!r} is not in the scan table {path}")
    return dict(row)


# ---------------------------------------------------------------------------- batches

_SIZES = {}


def job_sizes(cfg, wildcards):
    """The per-job sizes (facegeo.workflow.sizes.job_sizes) of the stage config `cfg`, for
    the job's data set: the sizes fixed in `cfg`, the others chosen from the numbers of
    scans and subjects of its scan table."""
    _key, table, _rows, members = _scan_table(wildcards)
    key = (id(cfg), len(table), len(members))
    if key not in _SIZES:
        _SIZES[key] = fgsizes.job_sizes(cfg, len(table), len(members))
    return _SIZES[key]


def scan_batches(wildcards):
    """The batches of the per-scan stages (facegeo.workflow.jobs.batches over the scan table)."""
    cfg = FRAMES[frames_root(wildcards)]
    return fgbatch.batches(scan_ids(wildcards), job_sizes(cfg, wildcards).scans_per_job)


def batch_ids(wildcards):
    return scan_batches(wildcards)[int(wildcards.batch)]


def input_frame_batches(wildcards):
    """Every frames batch's status table (the tracked output of rule frames)."""
    root = frames_root(wildcards)
    return [
        f"{root}/batches/frames/{b}.csv" for b in range(len(scan_batches(wildcards)))
    ]


def input_curve_batches(wildcards):
    root = curves_root(wildcards)
    return [
        f"{root}/batches/curves/{b}.csv" for b in range(len(scan_batches(wildcards)))
    ]


def input_batch_sources(wildcards):
    """The scan files of a frames batch, so that a changed scan reruns its batch."""
    return [str(scan_row(wildcards, s)["path"]) for s in batch_ids(wildcards)]


def params_frames_rows(wildcards):
    """Per scan of the batch: scan_id, path, units (its manifest cell, else dataset.units),
    nose_tip (the manifest's, or None: detect it)."""
    units = FRAMES[wildcards.fr]["dataset"]["units"]
    out = []
    for s in batch_ids(wildcards):
        row = scan_row(wildcards, s)
        out.append(
            {
                "scan_id": s,
                "path": str(row["path"]),
                **fgmanifest.scan_options(row, units),
            }
        )
    return out


def params_curves_rows(wildcards):
    """Per scan of the batch: scan_id, subject, expression, path."""
    out = []
    for s in batch_ids(wildcards):
        row = scan_row(wildcards, s)
        out.append(
            {k: str(row[k]) for k in ("scan_id", "subject", "expression", "path")}
        )
    return out


def params_frame_summaries(wildcards):
    root = frames_root(wildcards)
    return [
        fgbatch.frame_paths(root, s)["canonical_summary"] for s in scan_ids(wildcards)
    ]


def params_curve_stores(wildcards):
    """Every scan's curve store (a rejection marker for a rejected scan)."""
    root = curves_root(wildcards)
    return {s: fgbatch.curve_path(root, s) for s in scan_ids(wildcards)}


# ---------------------------------------------------------------------------- blocks


def refine_mode(wildcards):
    """True when the combination's distances are refined bounds (distance.mode refine)."""
    return run_config(wildcards)["distance"]["mode"] == "refine"


def _distance_blocks(wildcards, matrix):
    if refine_mode(wildcards):
        return [f"{wildcards.rr}/{matrix}/refine/matrix.npz"]
    size = job_sizes(run_config(wildcards), wildcards).distance_block
    return [
        f"{wildcards.rr}/{matrix}/blocks/{r}_{c}.npz"
        for r, c in fgbatch.blocks(len(_accepted_table(wildcards)[2]), size)
    ]


def input_distance_blocks(wildcards):
    return _distance_blocks(wildcards, "distances")


def input_fitted_distance_blocks(wildcards):
    return _distance_blocks(wildcards, "distances_fitted")


def input_refine_common(wildcards):
    """faces, tables and (for the fitted matrix) the metric file of a refine-mode job."""
    out = input_run_common(wildcards)
    if wildcards.matrix == "distances_fitted":
        out["metric"] = metric_file(wildcards.rr)
    return out


def input_refine_decisions(wildcards):
    """What the refinement keeps exact besides the matrix's own decisions: for the fitted
    matrix, its fusion with ICP (the ICP matrix; the fusion rule is in the metric file).
    """
    out = input_refine_common(wildcards)
    if wildcards.matrix == "distances_fitted":
        out["icp"] = matrix_stores(wildcards.rr)["icp"]
    return out


def input_refine_chunks(wildcards):
    """The chunks of exact distances the plan (a checkpoint) asked for."""
    plan = checkpoints.distance_refine_plan.get(
        rr=wildcards.rr, matrix=wildcards.matrix
    )
    with np.load(plan.output.plan) as z:
        count = int(z["chunks"])
    return [
        f"{wildcards.rr}/{wildcards.matrix}/refine/chunks/{k}.npz" for k in range(count)
    ]


def params_distance_rows(wildcards):
    size = job_sizes(run_config(wildcards), wildcards).distance_block
    return fgbatch.block_ids(accepted_ids(wildcards), wildcards.row, size)


def params_distance_cols(wildcards):
    size = job_sizes(run_config(wildcards), wildcards).distance_block
    return fgbatch.block_ids(accepted_ids(wildcards), wildcards.col, size)


def params_refine_pairs(wildcards):
    """Most pairs per chunk of exact distances (distance.refine_pairs)."""
    return job_sizes(run_config(wildcards), wildcards).refine_pairs


def _mode_option(wildcards):
    """distance.mode, recorded in the stores in mode refine only (exact stores unchanged)."""
    return {"mode": "refine"} if refine_mode(wildcards) else {}


def params_distance_options(wildcards):
    """The options recorded in the paper-metric matrix store."""
    cfg = run_config(wildcards)
    return {
        "weights": cfg["distance"]["weights"],
        "geodesic": cfg["geodesic"],
        **_mode_option(wildcards),
    }


def params_fitted_options(wildcards):
    """The options recorded in the fitted-metric matrix store."""
    return {
        "metric": metric_file(wildcards.rr),
        "geodesic": run_config(wildcards)["geodesic"],
        **_mode_option(wildcards),
    }


# ICP blocks cover every scan of the data set (a scan rejected later gives no row in the
# gathered matrix), so that combinations that differ in their curves share them.


def _icp_size(wildcards):
    return job_sizes(ICP[wildcards.ir], wildcards).baseline_block


def params_icp_rows(wildcards):
    return fgbatch.block_ids(scan_ids(wildcards), wildcards.row, _icp_size(wildcards))


def params_icp_cols(wildcards):
    return fgbatch.block_ids(scan_ids(wildcards), wildcards.col, _icp_size(wildcards))


def params_icp_meshes(wildcards):
    """The block's meshes: in their canonical frames (baseline.init canonical), else the
    pre-processed meshes in their own poses."""
    ids = sorted(set(params_icp_rows(wildcards)) | set(params_icp_cols(wildcards)))
    key = (
        "canonical_mesh"
        if ICP[wildcards.ir]["baseline"]["init"] == "canonical"
        else "preprocessed_mesh"
    )
    root = frames_root(wildcards)
    return {s: fgbatch.frame_paths(root, s)[key] for s in ids}


def input_icp_blocks(wildcards):
    """The blocks the baseline matrix is gathered from: the ICP blocks (mode pairwise), or
    the one block of all registered pairs (mode registered)."""
    root = icp_root(wildcards)
    if ICP[root]["baseline"]["mode"] == "registered":
        return [f"{root}/baseline/registered/pairs.npz"]
    size = job_sizes(ICP[root], wildcards).baseline_block
    return [
        f"{root}/baseline/blocks/{r}_{c}.npz"
        for r, c in fgbatch.blocks(len(_scan_table(wildcards)[2]), size)
    ]


def params_baseline_options(wildcards):
    """The baseline section as its mode reads it (facegeo.workflow.config.baseline_options)."""
    return fgconfig.baseline_options(ICP[wildcards.ir])


def params_run_baseline_options(wildcards):
    return fgconfig.baseline_options(run_config(wildcards))


# Mode registered: one reference from the scans' canonical meshes, a registration job per
# baseline.registered.scans_per_job scans, one job for all pairs.


def params_reference_meshes(wildcards):
    """Every scan's canonical mesh (the reference is built in the canonical frame)."""
    root = frames_root(wildcards)
    return {
        s: fgbatch.frame_paths(root, s)["canonical_mesh"] for s in scan_ids(wildcards)
    }


def register_batches(wildcards):
    """The registration jobs' scans: baseline.registered.scans_per_job a job."""
    size = job_sizes(ICP[wildcards.ir], wildcards).register_scans
    return fgbatch.batches(scan_ids(wildcards), size)


def params_register_meshes(wildcards):
    """The batch's meshes: canonical (baseline.init canonical) or pre-processed."""
    key = (
        "canonical_mesh"
        if ICP[wildcards.ir]["baseline"]["init"] == "canonical"
        else "preprocessed_mesh"
    )
    root = frames_root(wildcards)
    ids = register_batches(wildcards)[int(wildcards.batch)]
    return {s: fgbatch.frame_paths(root, s)[key] for s in ids}


def input_register_batches(wildcards):
    return [
        f"{wildcards.ir}/baseline/registered/batches/{b}.npz"
        for b in range(len(register_batches(wildcards)))
    ]


def input_train_reference(wildcards):
    """The registered baseline's reference, for the training pairs (mode registered)."""
    root = icp_root(wildcards)
    if ICP[root]["baseline"]["mode"] == "registered":
        return {"reference": f"{root}/baseline/registered/reference.npz"}
    return {}


# ---------------------------------------------------------------------------- inputs


def input_model(wildcards):
    """The morphable-model file (morphable data sets), so that a new model reruns the data."""
    ds = FRAMES[wildcards.fr]["dataset"]
    return [ds["model"]] if ds["kind"] == "morphable" else []


def input_manifest(wildcards):
    return FRAMES[wildcards.fr]["dataset"]["manifest"]


def input_curves_batch(wildcards):
    root = frames_root(wildcards)
    return {
        "frames": f"{root}/batches/frames/{wildcards.batch}.csv",
        "max_level": f"{wildcards.cr}/canonical/max_level.json",
        "scans": f"{root}/data/scans.csv",
    }


# ---------------------------------------------------------------------------- radial


def radial_enabled(rr):
    """True when the combination extracts radial curves (config radial.enabled)."""
    return bool(RUNS[rr].config["radial"]["enabled"])


def radial_metric_file(rr):
    """The fitted radial weights of the combination (None without a training set)."""
    if not radial_enabled(rr) or TRAIN[rr] is None:
        return None
    return f"{rr}/metric/radial_fitted.json"


def input_radial_curve_batch(wildcards):
    """The batch's level curves (their status table): a scan they rejected is passed on."""
    return f"{curves_root(wildcards)}/batches/curves/{wildcards.batch}.csv"


def input_radial_batches(wildcards):
    return [
        f"{wildcards.rr}/radial/batches/{b}.csv"
        for b in range(len(scan_batches(wildcards)))
    ]


def radial_model_file(rr):
    """The PCA model that restores the combination's missing radial curves (None unless
    radial.restore is pca)."""
    if RUNS[rr].config["radial"]["restore"] != "pca":
        return None
    return f"{rr}/metric/radial_model.npz"


def input_radial_gather(wildcards):
    out = {
        "batches": input_radial_batches(wildcards),
        "scans": accepted_path(wildcards),
        "table": scans_path(wildcards),
    }
    model = radial_model_file(wildcards.rr)
    if model is not None:
        out["model"] = model
    return out


def input_radial_metric_fit(wildcards):
    out = {
        "faces": f"{wildcards.rr}/metric/train/radial_faces.zarr",
        "batches": input_train_frame_batches(wildcards),
    }
    model = radial_model_file(wildcards.rr)
    if model is not None:
        out["model"] = model
    return out


def params_radial_stores(wildcards):
    """Every scan's radial store (a rejection marker for a rejected scan)."""
    return {s: fgradial.radial_path(wildcards.rr, s) for s in scan_ids(wildcards)}


def elastic_enabled(rr):
    """True when the level curves are also compared under the elastic metric."""
    return "elastic" in RUNS[rr].config["distance"]["curve_metrics"]


def input_radial_blocks(wildcards):
    """The per-curve blocks of a radial or elastic matrix."""
    folder = (
        "distances_elastic"
        if wildcards.radial_method == "elastic"
        else "distances_radial"
    )
    size = job_sizes(run_config(wildcards), wildcards).distance_block
    return [
        f"{wildcards.rr}/{folder}/blocks/{r}_{c}.npz"
        for r, c in fgbatch.blocks(len(_accepted_table(wildcards)[2]), size)
    ]


def input_radial_matrix(wildcards):
    out = {
        "blocks": input_radial_blocks(wildcards),
        "scans": accepted_path(wildcards),
        "table": scans_path(wildcards),
    }
    if wildcards.radial_method == "radial_fitted":
        out["metric"] = radial_metric_file(wildcards.rr)
    return out


def params_radial_options(wildcards):
    """The options recorded in a radial matrix store."""
    if wildcards.radial_method == "elastic":
        return {"curves": "level", "metric": "uniform"}
    radial = dict(run_config(wildcards)["radial"])
    radial.pop("train_pairs", None)  # the fit's, recorded in its own file
    return {
        "curves": "radial",
        "radial": radial,
        "metric": (
            radial_metric_file(wildcards.rr)
            if wildcards.radial_method == "radial_fitted"
            else "uniform"
        ),
    }


def input_radial_figure(wildcards):
    return {
        wildcards.radial_method: f"{wildcards.rr}/distances_{wildcards.radial_method}.zarr"
    }


def params_radial_figure_methods(wildcards):
    return [wildcards.radial_method]


def input_run_common(wildcards):
    """faces, the accepted table and the scan table of the job's combination."""
    cr = curves_root(wildcards)
    return {
        "faces": f"{cr}/faces.zarr",
        "scans": f"{cr}/data/accepted.csv",
        "table": f"{frames_root(wildcards)}/data/scans.csv",
    }


def input_metric(wildcards):
    """The fitted metric file, for rules that work under it (none: the paper's weights)."""
    path = metric_file(wildcards.rr)
    return {"metric": path} if path is not None else {}


def input_run_common_metric(wildcards):
    return {**input_run_common(wildcards), **input_metric(wildcards)}


# ---------------------------------------------------------------------------- outputs


def final_outputs(wildcards):
    """The targets of the default rule (all); a sweep's table and figure when config has a
    sweep."""
    if "sweep" in config:
        return ["results/sweep/table.csv", "results/sweep/sweep.png"]
    return [
        "results/faces.zarr",
        "results/means/_all.zarr",
        "results/recognition/summary.json",
        "results/report.html",
        *report_figures("results"),
    ]


# ---------------------------------------------------------------------------- means
# The Karcher means run a batch of subjects a job (karcher.subjects_per_job; batches:
# facegeo.workflow.jobs.subject_batches over the accepted subjects), each subject in its own
# files (facegeo.workflow.jobs.mean_paths, loo_path); the rules after them depend on the
# batches' status tables and find the files by these paths.


def subject_members(wildcards, subject):
    return list(_accepted_table(wildcards)[3].get(subject, []))


def loo_subjects(wildcards):
    """Subjects with 2 or more scans: each of their scans gets a leave-one-out mean."""
    members = _accepted_table(wildcards)[3]
    return sorted(s for s, ids in members.items() if len(ids) >= 2)


def mean_batches(wildcards):
    """The batches of subjects of the mean_subject jobs (every accepted subject)."""
    size = job_sizes(run_config(wildcards), wildcards).mean_subjects
    return fgbatch.subject_batches(_accepted_table(wildcards)[3], size)


def loo_batches(wildcards):
    """The batches of subjects of the mean_loo jobs (the subjects of 2 or more scans)."""
    size = job_sizes(run_config(wildcards), wildcards).loo_subjects
    return fgbatch.subject_batches(_accepted_table(wildcards)[3], size, min_scans=2)


def params_mean_batch(wildcards):
    """The batch's subjects, each with its accepted scans: [subject, [scan ids]] pairs."""
    batch = mean_batches(wildcards)[int(wildcards.batch)]
    return [[s, subject_members(wildcards, s)] for s in batch]


def params_loo_batch(wildcards):
    batch = loo_batches(wildcards)[int(wildcards.batch)]
    return [[s, subject_members(wildcards, s)] for s in batch]


def input_mean_batches(wildcards):
    """Every batch's status table of the subjects' means (the tracked output of mean_subject)."""
    return [
        f"{wildcards.rr}/batches/means/{b}.csv"
        for b in range(len(mean_batches(wildcards)))
    ]


def input_loo_batches(wildcards):
    return [
        f"{wildcards.rr}/batches/means_loo/{b}.csv"
        for b in range(len(loo_batches(wildcards)))
    ]


def params_subject_means(wildcards):
    """Each accepted subject's mean store, in subject order."""
    return [fgbatch.mean_paths(wildcards.rr, s)["store"] for s in subjects(wildcards)]


def params_loo_batch_means(wildcards):
    """The folders of leave-one-out means of the batch's subjects."""
    batch = loo_batches(wildcards)[int(wildcards.batch)]
    return [fgbatch.loo_path(wildcards.rr, s) for s in batch]


def input_karcher_batches(wildcards):
    return [
        f"{wildcards.rr}/recognition/karcher/{b}.csv"
        for b in range(len(loo_batches(wildcards)))
    ]


def figure_subject_mean(wildcards):
    """The mean store of the figure scan's subject."""
    subject = scan_row(wildcards, figure_scan(wildcards))["subject"]
    return fgbatch.mean_paths(wildcards.rr, subject)["store"]


def params_figure_subject_members(wildcards):
    return subject_members(
        wildcards, scan_row(wildcards, figure_scan(wildcards))["subject"]
    )


# ---------------------------------------------------------------------------- recognition


def matrix_stores(rr):
    """Each recognition method of the combination and the matrix store holding its (n, n)
    distances ("total"): paper (the seed's equal weights, distance.weights), fitted (the
    fitted metric, when there is one), icp. karcher and fusion are computed by the
    recognition rule from other inputs."""
    return {
        "paper": f"{rr}/distances.zarr",
        **(
            {"fitted": f"{rr}/distances_fitted.zarr"}
            if metric_file(rr) is not None
            else {}
        ),
        "icp": f"{rr}/baseline.zarr",
        **({"elastic": f"{rr}/distances_elastic.zarr"} if elastic_enabled(rr) else {}),
        **({"radial": f"{rr}/distances_radial.zarr"} if radial_enabled(rr) else {}),
        **(
            {"radial_fitted": f"{rr}/distances_radial_fitted.zarr"}
            if radial_metric_file(rr) is not None
            else {}
        ),
    }


def input_recognition(wildcards):
    rr = wildcards.rr
    inputs = {f"matrix_{name}": path for name, path in matrix_stores(rr).items()}
    inputs["karcher"] = f"{rr}/recognition/karcher_distances.csv"
    inputs["scans"] = accepted_path(wildcards)
    inputs["all_scans"] = scans_path(wildcards)
    inputs["rejected"] = f"{curves_root(wildcards)}/rejected.csv"
    inputs.update(input_metric(wildcards))
    if radial_metric_file(rr) is not None:
        inputs["radial_metric"] = radial_metric_file(rr)
    if radial_enabled(rr):
        inputs["radial_faces"] = f"{rr}/radial_faces.zarr"
    return inputs


def params_expressions(wildcards):
    return FRAMES[frames_root(wildcards)]["dataset"]["expressions"]


def figure_scan(wildcards):
    """The scan of the per-scan figures (config figures.scan, else facegeo.viz.selection)."""
    cfg = run_config(wildcards)
    return fgselection.figure_scan(
        accepted(wildcards),
        cfg["recognition"]["gallery_expression"],
        cfg["figures"]["scan"],
        known=scan_ids(wildcards),
        where=f"{curves_root(wildcards)}/rejected.csv",
    )


def figure_pairs(wildcards):
    """Scan pairs of the geodesic figures (facegeo.viz.selection.figure_pairs)."""
    return fgselection.figure_pairs(accepted(wildcards), figure_scan(wildcards))


def params_figure_pairs(wildcards):
    return {k: list(v) for k, v in figure_pairs(wildcards).items()}


def input_figure_scan(wildcards):
    """The figure scan's files (they exist once the accepted checkpoint has run)."""
    scan = figure_scan(wildcards)
    paths = fgbatch.frame_paths(frames_root(wildcards), scan)
    return {
        "raw": str(scan_row(wildcards, scan)["path"]),
        "preprocessed": paths["preprocessed_mesh"],
        "canonical": paths["canonical_mesh"],
        "arrays": paths["canonical_arrays"],
        "store": fgbatch.curve_path(curves_root(wildcards), scan),
    }


# The figures of a run in report order, each with its caption file (the same text in
# Snakemake's report and in report.html).
REPORT_DIR = os.path.normpath(os.path.join(workflow.current_basedir, "..", "report"))
FIGURES = (
    "cmc",
    "roc",
    "geodesic_same",
    "geodesic_different",
    "deformation",
    "mean_subject",
    "mean_all",
    "curves",
    "preprocess",
)


def report_figures(rr):
    """The combination's figures (the distance matrices of its methods, the fitted metric's
    weights when there is one), each with its caption."""
    out = {}
    for method in matrix_stores(rr):
        out[f"{rr}/figures/distance_matrix_{method}.png"] = read_caption(
            os.path.join(REPORT_DIR, f"distance_matrix_{method}.rst")
        )
    names = FIGURES + (("metric_weights",) if metric_file(rr) is not None else ())
    for name in names:
        out[f"{rr}/figures/{name}.png"] = read_caption(
            os.path.join(REPORT_DIR, f"{name}.rst")
        )
    return out


def input_report_figures(wildcards):
    return list(report_figures(wildcards.rr))


def report_captions(wildcards):
    return report_figures(wildcards.rr)


def input_report_views(wildcards):
    """What the report's 3D views show: the figure scan (canonical mesh and its curves) and
    its subject's Karcher mean (figure_subject_mean, written by a mean_subject
    batch)."""
    scan = figure_scan(wildcards)
    return {
        "view_mesh": fgbatch.frame_paths(frames_root(wildcards), scan)[
            "canonical_mesh"
        ],
        "view_store": fgbatch.curve_path(curves_root(wildcards), scan),
        "mean_batches": input_mean_batches(wildcards),
    }


def params_benchmark_patterns(wildcards):
    """Each rule's benchmark path pattern, so that the report credits every benchmark file to
    its rule."""
    return {r.name: str(r.benchmark) for r in workflow.rules if r.benchmark}


# ---------------------------------------------------------------------------- metric


def train_config(wildcards):
    return TRAIN[wildcards.rr]


def params_train_max_file_mib(wildcards):
    return TRAIN[wildcards.rr]["max_file_mib"]


# the training scans' frames batches per combination, from the training set's size as its
# config gives it (facegeo.workflow.sizes.train_frame_batches)
TRAIN_BATCHES = {
    rr: fgsizes.train_frame_batches(RUNS[rr].config, fgconfig.dataset_scans(train))
    for rr, train in TRAIN.items()
    if train is not None
}


def input_train_frame_batches(wildcards):
    """Every training frames batch's status table (rule metric_train_frames)."""
    rr = wildcards.rr
    return [
        f"{rr}/metric/train/batches/frames/{b}.csv" for b in range(TRAIN_BATCHES[rr])
    ]


def params_train_batches(wildcards):
    """How many batches the training scans are dealt to (each job takes its share)."""
    return TRAIN_BATCHES[wildcards.rr]


def params_train_units(wildcards):
    return TRAIN[wildcards.rr]["units"]


def input_train_model(wildcards):
    train = TRAIN[wildcards.rr]
    return (
        [train["model"]] if train is not None and train["kind"] == "morphable" else []
    )


def input_train_manifest(wildcards):
    train = TRAIN[wildcards.rr]
    return (
        [train["manifest"]] if train is not None and train["kind"] == "folder" else []
    )


def input_metric_file(wildcards):
    return metric_file(wildcards.rr)


def input_max_level(wildcards):
    return f"{curves_root(wildcards)}/canonical/max_level.json"


# ---------------------------------------------------------------------------- sweeps


def input_sweep_summaries(wildcards):
    return [f"{c.roots['run']}/recognition/summary.json" for c in PLAN]


def params_sweep_values():
    """Each combination's swept values, in the order of the summaries."""
    return [dict(c.values) for c in PLAN]


# ---------------------------------------------------------------------------- report


def input_faces(wildcards):
    return f"{curves_root(wildcards)}/faces.zarr"


def input_rejected(wildcards):
    return f"{curves_root(wildcards)}/rejected.csv"


def input_levels(wildcards):
    return f"{curves_root(wildcards)}/levels.csv"
