# The baseline distance: rigid ICP then symmetric mean closest-point distance, in blocks of rows
# and columns (upper triangle) over every scan of the data set (<ir>/baseline/blocks; a scan
# rejected by its frame gives NaN), gathered for the accepted scans into <rr>/baseline.zarr.
# With baseline.init canonical (default) the blocks read the meshes in their canonical frames
# and ICP starts from the identity; with pca they read the pre-processed meshes in their own
# poses. In a sweep the blocks are shared by every combination with the same frames and
# baseline keys.
#
# With baseline.mode registered (facegeo.eval.registered) the gather reads one block of all
# pairs instead: baseline_reference builds the reference surface from the canonical meshes,
# baseline_register registers baseline.registered.scans_per_job scans a job to it once (depth
# grids), and baseline_pairs compares every pair of depth grids by matrix products.


rule baseline_block:
    input:
        batches=input_frame_batches,
        scans=scans_path,
    output:
        block="{ir}/baseline/blocks/{row}_{col}.npz",
    log:
        "logs/{ir}/baseline/{row}_{col}.log",
    benchmark:
        "benchmarks/{ir}/baseline/{row}_{col}.tsv"
    priority: PRIORITY["baseline_block"]
    params:
        rows=params_icp_rows,
        cols=params_icp_cols,
        meshes=params_icp_meshes,
        options=params_baseline_options,
    script:
        "../scripts/baseline_block.py"


rule baseline_gather:
    input:
        blocks=input_icp_blocks,
        scans=accepted_path,
        table=scans_path,
    output:
        **pairs_csv_output("{rr}/baseline.csv"),
        store=directory("{rr}/baseline.zarr"),
    log:
        "logs/{rr}/baseline_gather.log",
    benchmark:
        "benchmarks/{rr}/baseline_gather.tsv"
    priority: PRIORITY["baseline_gather"]
    params:
        options=params_run_baseline_options,
    script:
        "../scripts/gather_matrix.py"


rule baseline_reference:
    input:
        batches=input_frame_batches,
        scans=scans_path,
    output:
        reference="{ir}/baseline/registered/reference.npz",
    log:
        "logs/{ir}/baseline/reference.log",
    benchmark:
        "benchmarks/{ir}/baseline/reference.tsv"
    threads: 1
    params:
        meshes=params_reference_meshes,
        options=params_baseline_options,
    script:
        "../scripts/baseline_reference.py"


rule baseline_register:
    input:
        batches=input_frame_batches,
        reference="{ir}/baseline/registered/reference.npz",
    output:
        batch="{ir}/baseline/registered/batches/{batch}.npz",
    log:
        "logs/{ir}/baseline/register/{batch}.log",
    benchmark:
        "benchmarks/{ir}/baseline/register/{batch}.tsv"
    threads: 1
    params:
        meshes=params_register_meshes,
        options=params_baseline_options,
    script:
        "../scripts/baseline_register.py"


rule baseline_pairs:
    input:
        batches=input_register_batches,
        reference="{ir}/baseline/registered/reference.npz",
    output:
        block="{ir}/baseline/registered/pairs.npz",
    log:
        "logs/{ir}/baseline/pairs.log",
    benchmark:
        "benchmarks/{ir}/baseline/pairs.tsv"
    threads: 1
    script:
        "../scripts/baseline_pairs.py"
