# The baseline distance: rigid ICP then symmetric mean closest-point distance, in blocks of rows
# and columns (upper triangle), gathered into one matrix store. With baseline.init canonical
# (default) the blocks read the meshes in their canonical frames (rule frame) and ICP starts
# from the identity; with pca they read the pre-processed meshes in their own poses.


rule baseline_block:
    input:
        meshes=input_baseline_block,
        scans="results/data/accepted.csv",
        table="results/data/scans.csv",
    output:
        block="results/baseline/blocks/{row}_{col}.npz",
    params:
        rows=params_block_rows,
        cols=params_block_cols,
        options=config["baseline"],
    log:
        "logs/baseline/{row}_{col}.log",
    benchmark:
        "benchmarks/baseline/{row}_{col}.tsv"
    script:
        "../scripts/baseline_block.py"


rule baseline_gather:
    input:
        blocks=input_baseline_blocks,
        scans="results/data/accepted.csv",
        table="results/data/scans.csv",
    output:
        store=directory("results/baseline.zarr"),
        csv="results/baseline.csv",
    params:
        options=config["baseline"],
    log:
        "logs/baseline_gather.log",
    benchmark:
        "benchmarks/baseline_gather.tsv"
    script:
        "../scripts/gather_matrix.py"
