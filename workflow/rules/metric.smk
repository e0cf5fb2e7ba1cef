# The fitted face metric (docs/method.md section 7), on a training data set of other identities:
#   metric_train_data   the training scans (generated, or a user's manifest) and their table
#   metric_train_frames the training scans through pre-processing and the frame, in batches
#                       (as the evaluated scans' frames: facegeo.workflow.jobs.frames_batch),
#                       before and beside the evaluated frames: they need no L ->
#                       results/metric/train/canonical/<scan>.ply|npz|json
#   metric_train_faces  their curves at the evaluated set's K, N and L (max_level), stacked ->
#                       results/metric/train/faces.zarr and summary.json
#   metric_train_icp    ICP baseline (on the canonical meshes, so before L is known) on every
#                       training genuine pair and a random subsample of
#                       the impostor pairs within the cross-validation folds: the mean and
#                       spread that z-normalise the ICP score, and the pairs the fusion
#                       weights are fitted on (baseline.mode registered: the training scans
#                       registered to the evaluated set's reference, their depth grids
#                       compared)
#   metric_fit          the weights (facegeo.eval.metric_learning.fit_metric) -> results/metric/fitted.json
#   distance_block_fitted / distance_gather_fitted
#                       distances under the fitted metric -> results/distances_fitted.zarr
# With distance.metric: FILE the training rules do not run; the file is used as it is.
# All below the combination's folder <rr> (results/ in a plain run).


if ANY_TRAIN is not None:

    if ANY_TRAIN["kind"] == "folder":

        rule metric_train_data:
            input:
                manifest=input_train_manifest,
            output:
                scans="{rr}/metric/train/scans.csv",
            log:
                "logs/{rr}/metric/train_data.log",
            benchmark:
                "benchmarks/{rr}/metric/train_data.tsv"
            priority: PRIORITY["metric_train_data"]
            script:
                "../scripts/data_folder.py"

    else:

        rule metric_train_data:
            input:
                model=input_train_model,
            output:
                scans="{rr}/metric/train/scans.csv",
                generated=directory("{rr}/metric/train/generated"),
            log:
                "logs/{rr}/metric/train_data.log",
            benchmark:
                "benchmarks/{rr}/metric/train_data.tsv"
            priority: PRIORITY["metric_train_data"]
            params:
                dataset=train_config,
            script:
                "../scripts/data_generate.py"

    rule metric_train_frames:
        input:
            scans="{rr}/metric/train/scans.csv",
        output:
            status="{rr}/metric/train/batches/frames/{batch}.csv",
        log:
            "logs/{rr}/metric/train_frames/{batch}.log",
        benchmark:
            "benchmarks/{rr}/metric/train_frames/{batch}.tsv"
        priority: PRIORITY["metric_train_frames"]
        params:
            batches=params_train_batches,
            units=params_train_units,
            preprocess=stage_param("run", "preprocess"),
            distance=stage_param("run", "curves", "distance"),
            safety=stage_param("run", "curves", "safety"),
            max_file_mib=params_train_max_file_mib,
        script:
            "../scripts/metric_train_frames.py"

    rule metric_train_faces:
        input:
            scans="{rr}/metric/train/scans.csv",
            batches=input_train_frame_batches,
            max_level=input_max_level,
        output:
            store=directory("{rr}/metric/train/faces.zarr"),
            summary="{rr}/metric/train/summary.json",
        log:
            "logs/{rr}/metric/train_faces.log",
        benchmark:
            "benchmarks/{rr}/metric/train_faces.tsv"
        priority: PRIORITY["metric_train_faces"]
        params:
            curves=stage_param("run", "curves"),
        script:
            "../scripts/metric_train_faces.py"

    rule metric_train_icp:
        input:
            unpack(input_train_reference),
            scans="{rr}/metric/train/scans.csv",
            batches=input_train_frame_batches,
        output:
            json="{rr}/metric/train/icp_impostors.json",
        log:
            "logs/{rr}/metric/train_icp.log",
        benchmark:
            "benchmarks/{rr}/metric/train_icp.tsv"
        priority: PRIORITY["metric_train_icp"]
        threads: 1
        params:
            options=params_run_baseline_options,
            pairs=stage_param("run", "metric", "icp_pairs"),
            seed=stage_param("run", "metric", "seed"),
            folds=stage_param("run", "metric", "folds"),
        script:
            "../scripts/metric_train_icp.py"

    rule metric_fit:
        input:
            faces="{rr}/metric/train/faces.zarr",
            summary="{rr}/metric/train/summary.json",
            icp="{rr}/metric/train/icp_impostors.json",
        output:
            metric="{rr}/metric/fitted.json",
        log:
            "logs/{rr}/metric/fit.log",
        benchmark:
            "benchmarks/{rr}/metric/fit.tsv"
        priority: PRIORITY["metric_fit"]
        params:
            metric=stage_param("run", "metric"),
            train=train_config,
            geodesic=stage_param("run", "geodesic"),
        script:
            "../scripts/metric_fit.py"


if ANY_METRIC:

    rule distance_block_fitted:
        input:
            unpack(input_run_common),
            metric=input_metric_file,
        output:
            block="{rr}/distances_fitted/blocks/{row}_{col}.npz",
        log:
            "logs/{rr}/distances_fitted/{row}_{col}.log",
        benchmark:
            "benchmarks/{rr}/distances_fitted/{row}_{col}.tsv"
        priority: PRIORITY["distance_block_fitted"]
        threads: 1
        params:
            rows=params_distance_rows,
            cols=params_distance_cols,
            weights=stage_param("run", "distance", "weights"),
            geodesic=stage_param("run", "geodesic"),
        script:
            "../scripts/distance_block.py"

    rule distance_gather_fitted:
        input:
            blocks=input_fitted_distance_blocks,
            scans=accepted_path,
            table=scans_path,
            metric=input_metric_file,
        output:
            **pairs_csv_output("{rr}/distances_fitted.csv"),
            store=directory("{rr}/distances_fitted.zarr"),
        log:
            "logs/{rr}/distance_gather_fitted.log",
        benchmark:
            "benchmarks/{rr}/distance_gather_fitted.tsv"
        priority: PRIORITY["distance_gather_fitted"]
        params:
            options=params_fitted_options,
        script:
            "../scripts/gather_matrix.py"

    # the fitted metric's weights and its distance matrix, in one job
    rule figure_metric:
        input:
            metric=input_metric_file,
            mean="{rr}/means/_all.zarr",
            fitted="{rr}/distances_fitted.zarr",
        output:
            png=report(
                "{rr}/figures/metric_weights.png",
                caption="../report/metric_weights.rst",
                category="Fitted metric",
            ),
            pdf="{rr}/figures/metric_weights.pdf",
            fitted_png=report(
                "{rr}/figures/distance_matrix_fitted.png",
                caption="../report/distance_matrix_fitted.rst",
                category="Distances",
                labels={"method": "fitted"},
            ),
            fitted_pdf="{rr}/figures/distance_matrix_fitted.pdf",
        log:
            "logs/{rr}/figures/metric.log",
        benchmark:
            "benchmarks/{rr}/figures/metric.tsv"
        params:
            methods=["fitted"],
            expressions=params_expressions,
        script:
            "../scripts/figure_metric.py"
