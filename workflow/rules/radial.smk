# Radial curves under the elastic metric (config radial.enabled; Drira et al. 2013), beside
# the level curves, on the same accepted scans:
#   radial_curves       per batch of scans: n_radial curves from the nose tip of each canonical
#                       mesh -> <rr>/radial/curves/<scan>.zarr; status <rr>/radial/batches/<b>.csv
#   radial_gather       the accepted scans' radial faces stacked -> <rr>/radial_faces.zarr
#   radial_block        per block of pairs: the per-curve elastic distances (R, C, K)
#                       -> <rr>/distances_radial/blocks/<row>_<col>.npz
#   radial_matrix       radial (equal weights) and radial_fitted (the fitted per-angle
#                       weights) from the same blocks -> <rr>/distances_<method>.zarr
#   elastic_block       with distance.curve_metrics [bending, elastic]: the level curves'
#                       per-level closed elastic distances -> <rr>/distances_elastic/blocks/;
#                       radial_matrix makes <rr>/distances_elastic.zarr of them
#   radial_train_faces  the training scans' radial faces, from their frames
#                       -> <rr>/metric/train/radial_faces.zarr
#   radial_model        with radial.restore pca: the per-angle PCA model of the training
#                       faces' curves -> <rr>/metric/radial_model.npz (radial_gather and
#                       radial_metric_fit restore their faces with it)
#   radial_metric_fit   the per-angle weights fitted on the training faces, with the impostor
#                       statistics of the fusions -> <rr>/metric/radial_fitted.json


wildcard_constraints:
    radial_method="radial|radial_fitted|elastic",


rule radial_curves:
    input:
        curves=input_radial_curve_batch,
        max_level=input_max_level,
        scans=scans_path,
    output:
        status="{rr}/radial/batches/{batch}.csv",
    log:
        "logs/{rr}/radial/curves/{batch}.log",
    benchmark:
        "benchmarks/{rr}/radial/curves/{batch}.tsv"
    priority: PRIORITY["radial_curves"]
    params:
        rows=params_curves_rows,
        frames_root=frames_root,
        curves_root=curves_root,
        radial=stage_param("run", "radial"),
        on_scan_error=stage_param("run", "on_scan_error"),
    script:
        "../scripts/radial_curves.py"


rule radial_gather:
    input:
        unpack(input_radial_gather),
    output:
        store=directory("{rr}/radial_faces.zarr"),
    log:
        "logs/{rr}/radial/gather.log",
    benchmark:
        "benchmarks/{rr}/radial/gather.tsv"
    priority: PRIORITY["radial_gather"]
    params:
        stores=params_radial_stores,
    script:
        "../scripts/radial_gather.py"


rule radial_block:
    input:
        faces="{rr}/radial_faces.zarr",
        scans=accepted_path,
    output:
        block="{rr}/distances_radial/blocks/{row}_{col}.npz",
    log:
        "logs/{rr}/distances_radial/{row}_{col}.log",
    benchmark:
        "benchmarks/{rr}/distances_radial/{row}_{col}.tsv"
    priority: PRIORITY["radial_block"]
    threads: 1
    params:
        rows=params_distance_rows,
        cols=params_distance_cols,
    script:
        "../scripts/radial_block.py"


rule elastic_block:
    input:
        unpack(input_run_common),
    output:
        block="{rr}/distances_elastic/blocks/{row}_{col}.npz",
    log:
        "logs/{rr}/distances_elastic/{row}_{col}.log",
    benchmark:
        "benchmarks/{rr}/distances_elastic/{row}_{col}.tsv"
    priority: PRIORITY["radial_block"]
    threads: 1
    params:
        rows=params_distance_rows,
        cols=params_distance_cols,
    script:
        "../scripts/elastic_block.py"


rule radial_matrix:
    input:
        unpack(input_radial_matrix),
    output:
        store=directory("{rr}/distances_{radial_method}.zarr"),
    log:
        "logs/{rr}/distances_{radial_method}_gather.log",
    benchmark:
        "benchmarks/{rr}/distances_{radial_method}_gather.tsv"
    priority: PRIORITY["radial_matrix"]
    params:
        options=params_radial_options,
    script:
        "../scripts/radial_matrix.py"


if ANY_TRAIN is not None:

    rule radial_train_faces:
        input:
            scans="{rr}/metric/train/scans.csv",
            batches=input_train_frame_batches,
            max_level=input_max_level,
        output:
            store=directory("{rr}/metric/train/radial_faces.zarr"),
        log:
            "logs/{rr}/metric/radial_train_faces.log",
        benchmark:
            "benchmarks/{rr}/metric/radial_train_faces.tsv"
        priority: PRIORITY["radial_train_faces"]
        params:
            radial=stage_param("run", "radial"),
        script:
            "../scripts/radial_train_faces.py"

    rule radial_model:
        input:
            faces="{rr}/metric/train/radial_faces.zarr",
        output:
            model="{rr}/metric/radial_model.npz",
        log:
            "logs/{rr}/metric/radial_model.log",
        benchmark:
            "benchmarks/{rr}/metric/radial_model.tsv"
        priority: PRIORITY["radial_model"]
        script:
            "../scripts/radial_model.py"

    rule radial_metric_fit:
        input:
            unpack(input_radial_metric_fit),
        output:
            metric="{rr}/metric/radial_fitted.json",
        log:
            "logs/{rr}/metric/radial_fit.log",
        benchmark:
            "benchmarks/{rr}/metric/radial_fit.tsv"
        priority: PRIORITY["radial_metric_fit"]
        params:
            radial=stage_param("run", "radial"),
            metric=stage_param("run", "metric"),
            train=train_config,
        script:
            "../scripts/radial_metric_fit.py"


# the distance matrix of each method under the elastic metric (radial, radial_fitted,
# elastic), as figure_distance_matrices draws the others
rule figure_radial_matrix:
    input:
        unpack(input_radial_figure),
    output:
        png=report(
            "{rr}/figures/distance_matrix_{radial_method}.png",
            caption="../report/distance_matrix_elastic_metric.rst",
            category="Distances",
            labels={"method": "{radial_method}"},
        ),
        pdf="{rr}/figures/distance_matrix_{radial_method}.pdf",
    log:
        "logs/{rr}/figures/distance_matrix_{radial_method}.log",
    benchmark:
        "benchmarks/{rr}/figures/distance_matrix_{radial_method}.tsv"
    params:
        methods=params_radial_figure_methods,
        expressions=params_expressions,
    script:
        "../scripts/figure_distance_matrix.py"
