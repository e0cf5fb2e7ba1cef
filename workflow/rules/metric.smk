# The fitted face metric (method.md section 7), on a training data set of other identities:
#   metric_train_data   the training scans (generated, or a user's manifest) and their table
#   metric_train_faces  every training scan through the per-scan steps (pre-processing, frame,
#                       curves at the evaluated set's K, N and L) in one job, threads in
#                       parallel -> results/metric/train/faces.zarr and canonical meshes
#   metric_train_icp    ICP baseline on every training genuine pair and a random subsample of
#                       the impostor pairs within the cross-validation folds: the mean and
#                       spread that z-normalise the ICP score, and the pairs the fusion
#                       weights are fitted on
#   metric_fit          the weights (facegeo.metric.fit_metric) -> results/metric/fitted.json
#   distance_block_fitted / distance_gather_fitted
#                       distances under the fitted metric -> results/distances_fitted.zarr
# With distance.metric: FILE the training rules do not run; the file is used as it is.

if TRAIN is not None:

    if TRAIN["kind"] == "folder":

        rule metric_train_data:
            input:
                manifest=input_train_manifest,
            output:
                scans="results/metric/train/scans.csv",
            log:
                "logs/metric/train_data.log",
            benchmark:
                "benchmarks/metric/train_data.tsv"
            script:
                "../scripts/data_folder.py"

    else:

        rule metric_train_data:
            input:
                model=input_train_model,
            output:
                scans="results/metric/train/scans.csv",
                generated=directory("results/metric/train/generated"),
            params:
                dataset=TRAIN,
            log:
                "logs/metric/train_data.log",
            benchmark:
                "benchmarks/metric/train_data.tsv"
            script:
                "../scripts/data_generate.py"

    rule metric_train_faces:
        input:
            scans="results/metric/train/scans.csv",
            max_level="results/canonical/max_level.json",
        output:
            store=directory("results/metric/train/faces.zarr"),
            meshes=directory("results/metric/train/canonical"),
            summary="results/metric/train/summary.json",
        params:
            preprocess=config["preprocess"],
            curves=config["curves"],
        threads: 8  # scaled down to --cores
        log:
            "logs/metric/train_faces.log",
        benchmark:
            "benchmarks/metric/train_faces.tsv"
        script:
            "../scripts/metric_train_faces.py"

    rule metric_train_icp:
        input:
            meshes="results/metric/train/canonical",
            summary="results/metric/train/summary.json",
        output:
            json="results/metric/train/icp_impostors.json",
        params:
            options=config["baseline"],
            pairs=config["metric"]["icp_pairs"],
            seed=config["metric"]["seed"],
            folds=config["metric"]["folds"],
        threads: 1
        log:
            "logs/metric/train_icp.log",
        benchmark:
            "benchmarks/metric/train_icp.tsv"
        script:
            "../scripts/metric_train_icp.py"

    rule metric_fit:
        input:
            faces="results/metric/train/faces.zarr",
            summary="results/metric/train/summary.json",
            icp="results/metric/train/icp_impostors.json",
        output:
            metric="results/metric/fitted.json",
        params:
            metric=config["metric"],
            train=TRAIN,
            geodesic=config["geodesic"],
        log:
            "logs/metric/fit.log",
        benchmark:
            "benchmarks/metric/fit.tsv"
        script:
            "../scripts/metric_fit.py"


if METRIC_FILE is not None:

    rule distance_block_fitted:
        input:
            faces="results/faces.zarr",
            scans="results/data/accepted.csv",
            table="results/data/scans.csv",
            metric=METRIC_FILE,
        output:
            block="results/distances_fitted/blocks/{row}_{col}.npz",
        params:
            rows=params_distance_rows,
            cols=params_distance_cols,
            weights=config["distance"]["weights"],
            geodesic=config["geodesic"],
        threads: 1
        log:
            "logs/distances_fitted/{row}_{col}.log",
        benchmark:
            "benchmarks/distances_fitted/{row}_{col}.tsv"
        script:
            "../scripts/distance_block.py"

    rule distance_gather_fitted:
        input:
            blocks=input_fitted_distance_blocks,
            scans="results/data/accepted.csv",
            table="results/data/scans.csv",
            metric=METRIC_FILE,
        output:
            store=directory("results/distances_fitted.zarr"),
            csv="results/distances_fitted.csv",
        params:
            options={"metric": METRIC_FILE, "geodesic": config["geodesic"]},
        log:
            "logs/distance_gather_fitted.log",
        benchmark:
            "benchmarks/distance_gather_fitted.tsv"
        script:
            "../scripts/gather_matrix.py"

    rule figure_metric_weights:
        input:
            metric=METRIC_FILE,
            mean="results/means/_all.zarr",
        output:
            png=report("results/figures/metric_weights.png",
                       caption="../report/metric_weights.rst", category="Fitted metric"),
            pdf="results/figures/metric_weights.pdf",
        log:
            "logs/figures/metric_weights.log",
        benchmark:
            "benchmarks/figures/metric_weights.tsv"
        script:
            "../scripts/figure_metric_weights.py"
