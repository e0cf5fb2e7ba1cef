# Helpers shared by the rules: config validation, the scan table, blocks, input functions.
#
# The scan table is known only once the `data` checkpoint has run (generated data sets are
# written by it; a user's manifest is validated and normalised by it), so every input
# function that needs scan ids goes through `scans()`, which asks the checkpoint.

import json
import math
import os

import pandas as pd
from snakemake.utils import validate

from facegeo import config as fgconfig
from facegeo.dataset import SCAN_ID_PATTERN

validate(config, schema="../schemas/config.schema.yaml")
# defaults of the sections backed by library classes (preprocess, curves) come from them
config.update(fgconfig.with_defaults(config))

DATASET = config["dataset"]

if config["curves"]["min_levels"] is not None and \
        config["curves"]["min_levels"] > config["curves"]["levels"]:
    raise ValueError(f"config curves.min_levels = {config['curves']['min_levels']} exceeds "
                     f"curves.levels = {config['curves']['levels']}")

def _train_dataset():
    """metric.train with the dataset defaults filled in (None when no fit)."""
    import yaml

    train = config["metric"]["train"]
    if train is None:
        return None
    with open(workflow.source_path("../schemas/config.schema.yaml")) as fh:
        props = yaml.safe_load(fh)["properties"]["dataset"]["properties"]
    out = {k: v["default"] for k, v in props.items() if "default" in v}
    out.update(train)
    for key, kind in (("model", "morphable"), ("manifest", "folder")):
        if out["kind"] == kind and key not in out:
            raise ValueError(f"config metric.train: kind {kind} needs {key}")
    same = out["kind"] == DATASET["kind"] and (
        out.get("manifest") == DATASET.get("manifest") if out["kind"] == "folder" else
        out["seed"] == DATASET["seed"] and out.get("model") == DATASET.get("model"))
    if same:
        raise ValueError("config metric.train: the training data set would hold the evaluated "
                         "identities (same kind and seed, or the same manifest); fit on other "
                         "identities (e.g. another seed)")
    return out


TRAIN = _train_dataset()
# The fitted metric: a given file, or the one fitted on metric.train (None: paper only).
METRIC_FILE = (config["distance"]["metric"] if config["distance"]["metric"] is not None
               else ("results/metric/fitted.json" if TRAIN is not None else None))

# Scan ids and subject labels become file names and wildcard values; facegeo.dataset allows
# exactly these scan ids, and the data rule rejects subject labels outside this pattern.
ID_PATTERN = SCAN_ID_PATTERN.pattern


def _scan_constraint():
    """A user's manifest is known now: constrain {scan} to its ids exactly. Generated data sets
    get their ids from the data checkpoint, so {scan} is constrained to the id pattern."""
    import re

    if DATASET["kind"] == "folder" and os.path.isfile(DATASET["manifest"]):
        from facegeo.dataset import read_manifest

        ids = read_manifest(DATASET["manifest"], check_files=False)["scan_id"]
        return "|".join(re.escape(i) for i in sorted(ids, key=len, reverse=True))
    return ID_PATTERN


wildcard_constraints:
    scan=_scan_constraint(),
    subject=ID_PATTERN,
    row="[0-9]+",
    col="[0-9]+",


# ---------------------------------------------------------------------------- scan table


_SCANS_CACHE = {}


def scans():
    """The scan table (scan_id, subject, expression, path, ...) written by the data checkpoint
    (read once per version of the file: input functions call this for every job)."""
    path = checkpoints.data.get().output.scans
    key = (path, os.stat(path).st_mtime_ns)
    if key not in _SCANS_CACHE:
        _SCANS_CACHE.clear()
        _SCANS_CACHE[key] = pd.read_csv(path, dtype={"scan_id": str, "subject": str,
                                                     "expression": str, "path": str},
                                        keep_default_na=False)
    return _SCANS_CACHE[key].copy()


def scan_ids():
    return scans()["scan_id"].tolist()


_ACCEPTED_CACHE = {}


def accepted():
    """The scans every step after the curves uses: the scan table without the rejected
    scans, written by the `accepted` checkpoint (results/data/accepted.csv)."""
    path = checkpoints.accepted.get().output.scans
    key = (path, os.stat(path).st_mtime_ns)
    if key not in _ACCEPTED_CACHE:
        _ACCEPTED_CACHE.clear()
        _ACCEPTED_CACHE[key] = pd.read_csv(path, dtype={"scan_id": str, "subject": str,
                                                        "expression": str, "path": str},
                                           keep_default_na=False)
    return _ACCEPTED_CACHE[key].copy()


def accepted_ids():
    return accepted()["scan_id"].tolist()


def subjects():
    return sorted(accepted()["subject"].unique().tolist())


_ROWS_CACHE = {}


def scan_row(scan):
    """The scan's row of the scan table (a dict from scan id to row, built once per version
    of the table: per-scan input functions call this for every job)."""
    path = checkpoints.data.get().output.scans
    key = (path, os.stat(path).st_mtime_ns)
    if key not in _ROWS_CACHE:
        _ROWS_CACHE.clear()
        table = scans()
        _ROWS_CACHE[key] = {sid: table.iloc[i] for i, sid in enumerate(table["scan_id"])}
    row = _ROWS_CACHE[key].get(scan)
    if row is None:
        raise ValueError(f"scan {scan!r} is not in the scan table {path}")
    return row.copy()


# ---------------------------------------------------------------------------- blocks


def block_count(block_size):
    return max(1, math.ceil(len(accepted()) / int(block_size)))


def block_pairs(block_size):
    """Upper-triangle block indices (row <= col) covering the symmetric matrix."""
    n = block_count(block_size)
    return [(r, c) for r in range(n) for c in range(r, n)]


def block_slice(index, block_size):
    """Scan ids of one block of rows or columns (accepted scans)."""
    ids = accepted_ids()
    size = int(block_size)
    return ids[int(index) * size: (int(index) + 1) * size]


# ---------------------------------------------------------------------------- input functions


def input_model(wildcards):
    """The morphable-model file (morphable data sets), so that a new model reruns the data."""
    return [DATASET["model"]] if DATASET["kind"] == "morphable" else []


def input_scan_file(wildcards):
    return scan_row(wildcards.scan)["path"]


def input_all_preprocessed(wildcards):
    return expand("results/preprocessed/{scan}.ply", scan=scan_ids())


def input_all_frames(wildcards):
    return expand("results/canonical/{scan}.json", scan=scan_ids())


def input_all_curves(wildcards):
    return expand("results/curves/{scan}.zarr", scan=scan_ids())


def input_accepted_curves(wildcards):
    return expand("results/curves/{scan}.zarr", scan=accepted_ids())


def params_units(wildcards):
    """The scan's units: its manifest `units` cell when given, else dataset.units."""
    row = scan_row(wildcards.scan)
    cell = str(row["units"]).strip() if "units" in row.index else ""
    return cell if cell not in ("", "nan") else DATASET["units"]


def params_scan_row(wildcards):
    """The scan's manifest row (scan_id, subject, expression, ...) as a plain dict."""
    row = scan_row(wildcards.scan)
    return {k: str(v) for k, v in row.items() if k in ("scan_id", "subject", "expression", "path")}


def params_nose_tip(wildcards):
    """A nose tip given in the manifest (scan coordinates, mm), or None to detect it."""
    row = scan_row(wildcards.scan)
    if all(k in row.index for k in ("nose_x", "nose_y", "nose_z")):
        values = [row["nose_x"], row["nose_y"], row["nose_z"]]
        if all(str(v).strip() not in ("", "nan") for v in values):
            return [float(v) for v in values]
    return None


def input_baseline_block(wildcards):
    """The block's meshes: in their canonical frames (init canonical), else pre-processed."""
    size = config["baseline"]["block_size"]
    ids = sorted(set(block_slice(wildcards.row, size)) | set(block_slice(wildcards.col, size)))
    folder = "canonical" if config["baseline"]["init"] == "canonical" else "preprocessed"
    return expand(f"results/{folder}/{{scan}}.ply", scan=ids)


def input_baseline_blocks(wildcards):
    size = config["baseline"]["block_size"]
    return [f"results/baseline/blocks/{r}_{c}.npz" for r, c in block_pairs(size)]


def input_distance_blocks(wildcards):
    size = config["distance"]["block_size"]
    return [f"results/distances/blocks/{r}_{c}.npz" for r, c in block_pairs(size)]


def input_fitted_distance_blocks(wildcards):
    size = config["distance"]["block_size"]
    return [f"results/distances_fitted/blocks/{r}_{c}.npz" for r, c in block_pairs(size)]


def params_distance_rows(wildcards):
    return block_slice(wildcards.row, config["distance"]["block_size"])


def params_distance_cols(wildcards):
    return block_slice(wildcards.col, config["distance"]["block_size"])


def params_block_rows(wildcards):
    return block_slice(wildcards.row, config["baseline"]["block_size"])


def params_block_cols(wildcards):
    return block_slice(wildcards.col, config["baseline"]["block_size"])


# ---------------------------------------------------------------------------- sweeps


def sweep_base_config():
    """This run's config without the sweep: what every combination starts from."""
    return {k: v for k, v in config.items() if k != "sweep"}


def sweep_table():
    """One row per combination of the sweep's values (columns: section__key), each checked
    to give a valid config (facegeo.config.sweep_combinations)."""
    schema = fgconfig.load_schema(workflow.source_path("../schemas/config.schema.yaml"))
    rows = fgconfig.sweep_combinations(config, schema)
    return pd.DataFrame(rows, columns=sorted(rows[0]))


def params_sweep_values(wildcards):
    """The combination's values, nested like the config (numpy scalars made plain)."""
    values = SWEEP.instance(wildcards)
    return fgconfig.nest({k: (v.item() if hasattr(v, "item") else v) for k, v in values.items()})


# ---------------------------------------------------------------------------- outputs


def final_outputs(wildcards):
    """What `rule all` asks for: the sweep's table and figure when config has a sweep."""
    if "sweep" in config:
        return ["results/sweep/table.csv", "results/sweep/sweep.png"]
    return [
        "results/faces.zarr",
        "results/means/_all.zarr",
        "results/recognition/summary.json",
        "results/report.html",
        *input_report_figures(wildcards),
    ]


# ---------------------------------------------------------------------------- means


def subject_members(subject):
    table = accepted()
    return sorted(table[table["subject"] == subject]["scan_id"].tolist())


def loo_scans():
    """Scans whose subject has other scans: they get a leave-one-out mean."""
    table = accepted()
    counts = table["subject"].value_counts()
    return sorted(table[table["subject"].map(counts) >= 2]["scan_id"].tolist())


def params_subject_members(wildcards):
    return subject_members(wildcards.subject)


def params_subject_label(wildcards):
    return f"subject {wildcards.subject}"


def params_loo_members(wildcards):
    subject = scan_row(wildcards.scan)["subject"]
    return [s for s in subject_members(subject) if s != wildcards.scan]


def params_loo_label(wildcards):
    return f"subject {scan_row(wildcards.scan)['subject']} without {wildcards.scan}"


def input_subject_means(wildcards):
    return expand("results/means/{subject}.zarr", subject=subjects())


def input_loo_means(wildcards):
    return expand("results/means/loo/{scan}.zarr", scan=loo_scans())


def input_figure_subject_mean(wildcards):
    return f"results/means/{scan_row(figure_scan())['subject']}.zarr"


def params_figure_subject_members(wildcards):
    return subject_members(scan_row(figure_scan())["subject"])


# ---------------------------------------------------------------------------- recognition

# Each recognition method and the matrix store holding its (n, n) distances ("total"):
# paper (the seed's equal weights, distance.weights), fitted (the fitted metric, when there is
# one), icp. karcher and fusion are computed by the recognition rule from other inputs.
MATRIX_STORES = {
    "paper": "results/distances.zarr",
    **({"fitted": "results/distances_fitted.zarr"} if METRIC_FILE is not None else {}),
    "icp": "results/baseline.zarr",
}

wildcard_constraints:
    method="|".join(MATRIX_STORES),


def input_recognition(wildcards):
    inputs = {f"matrix_{name}": path for name, path in MATRIX_STORES.items()}
    inputs["karcher"] = "results/recognition/karcher_distances.csv"
    inputs["scans"] = "results/data/accepted.csv"
    inputs["all_scans"] = "results/data/scans.csv"
    inputs["rejected"] = "results/rejected.csv"
    if METRIC_FILE is not None:
        inputs["metric"] = METRIC_FILE
    return inputs


def input_metric(wildcards):
    """The fitted metric file, for rules that work under it (none: the paper's weights)."""
    return [METRIC_FILE] if METRIC_FILE is not None else []


def input_train_model(wildcards):
    return [TRAIN["model"]] if TRAIN is not None and TRAIN["kind"] == "morphable" else []


def input_train_manifest(wildcards):
    return [TRAIN["manifest"]] if TRAIN is not None and TRAIN["kind"] == "folder" else []


def input_matrix_store(wildcards):
    return MATRIX_STORES[wildcards.method]


def figure_scan():
    """The scan shown in the per-scan figures (config figures.scan, else the first gallery scan)."""
    chosen = config["figures"]["scan"]
    table = accepted()
    if chosen is not None:
        if chosen not in set(table["scan_id"]):
            if chosen in set(scans()["scan_id"]):
                raise ValueError(f"config figures.scan: scan {chosen!r} was rejected (see "
                                 f"results/rejected.csv); choose another or null")
            raise ValueError(f"config figures.scan: {chosen!r} is not a scan id of the data set")
        return chosen
    if table.empty:
        raise ValueError("every scan was rejected (see results/rejected.csv): nothing to analyse")
    gallery = table[table["expression"] == config["recognition"]["gallery_expression"]]
    return sorted((gallery if len(gallery) else table)["scan_id"])[0]


def figure_pairs():
    """Scan pairs of the geodesic-path figures: the figure scan to another expression of the
    same subject ("same": smile when there is one) and to the next subject's scan of the same
    expression ("different")."""
    table = accepted().sort_values("scan_id")
    a = figure_scan()
    ra = table[table["scan_id"] == a].iloc[0]
    own = table[(table["subject"] == ra["subject"]) & (table["scan_id"] != a)]
    smile = own[own["expression"] == "smile"]
    pairs = {}
    if len(own):
        pairs["same"] = (a, (smile if len(smile) else own)["scan_id"].iloc[0])
    others = table[table["subject"] != ra["subject"]]
    same_expr = others[others["expression"] == ra["expression"]]
    if len(others):
        pairs["different"] = (a, (same_expr if len(same_expr) else others)["scan_id"].iloc[0])
    return pairs


def params_figure_pairs(wildcards):
    return {k: list(v) for k, v in figure_pairs().items()}


def input_figure_scan(wildcards):
    scan = figure_scan()
    return {"raw": scan_row(scan)["path"], "preprocessed": f"results/preprocessed/{scan}.ply",
            "canonical": f"results/canonical/{scan}.ply", "arrays": f"results/canonical/{scan}.npz",
            "store": f"results/curves/{scan}.zarr"}


FIGURE_CAPTIONS = {
    **{f"results/figures/distance_matrix_{m}.png":
       f"Distance matrix ({m}), scans grouped by subject (cf. paper Fig. 13): dark is near."
       for m in MATRIX_STORES},
    "results/figures/cmc.png": "Identification: cumulative match characteristic per method.",
    "results/figures/roc.png": "Verification: ROC per method (log FAR axis; dashed: FAR 0.001).",
    "results/figures/geodesic_same.png": "Geodesic path in the face space between two scans "
                                         "of one person, five surfaces along it and the path "
                                         "energy per straightening iteration (cf. Figs. 8-9).",
    "results/figures/geodesic_different.png": "Geodesic path between two different people, "
                                              "with its energy (cf. paper Figs. 10-11).",
    "results/figures/deformation.png": "Deformation magnitude |dPsi/dt(0)| of the same-person "
                                       "geodesic on the source face (cf. paper Fig. 12).",
    "results/figures/mean_subject.png": "Karcher mean of one subject's expressions beside "
                                        "them (cf. paper Fig. 14).",
    "results/figures/mean_all.png": "Karcher mean of all subjects' means beside them "
                                    "(cf. paper Fig. 15).",
    "results/figures/curves.png": "Level curves of the surface distance from the nose tip on "
                                  "one scan, canonical frame (cf. paper Fig. 4).",
    "results/figures/preprocess.png": "One scan before and after pre-processing, seen in its "
                                      "canonical frame (cf. paper Fig. 2).",
}


if METRIC_FILE is not None:
    FIGURE_CAPTIONS["results/figures/metric_weights.png"] = (
        "The fitted metric painted on the curves of the mean face: the velocity weight of "
        "every level and arc (colour, log scale), the start-point weight of every level (dot "
        "size), and each part's weight per level.")


def input_report_figures(wildcards):
    return list(FIGURE_CAPTIONS)


def report_captions(wildcards):
    return dict(FIGURE_CAPTIONS)


def input_report_views(wildcards):
    """What the report's 3D views show: the figure scan (canonical mesh and its curves) and
    its subject's Karcher mean."""
    scan = figure_scan()
    return {"view_mesh": f"results/canonical/{scan}.ply",
            "view_store": f"results/curves/{scan}.zarr",
            "view_mean": input_figure_subject_mean(wildcards)}


def params_benchmark_patterns(wildcards):
    """Each rule's benchmark path pattern, so that the report credits every benchmark file to
    its rule."""
    return {r.name: str(r.benchmark) for r in workflow.rules if r.benchmark}
