# Geodesic distances in the face space H between all pairs of scans, in blocks of rows and
# columns (upper triangle; block size: distance.block_size), gathered into
# results/distances.zarr (total and the three parts) and results/distances.csv.


rule distance_block:
    input:
        faces="results/faces.zarr",
        scans="results/data/accepted.csv",
        table="results/data/scans.csv",
    output:
        block="results/distances/blocks/{row}_{col}.npz",
    params:
        rows=params_distance_rows,
        cols=params_distance_cols,
        weights=config["distance"]["weights"],
        geodesic=config["geodesic"],
    threads: 1
    log:
        "logs/distances/{row}_{col}.log",
    benchmark:
        "benchmarks/distances/{row}_{col}.tsv"
    script:
        "../scripts/distance_block.py"


rule distance_gather:
    input:
        blocks=input_distance_blocks,
        scans="results/data/accepted.csv",
        table="results/data/scans.csv",
    output:
        store=directory("results/distances.zarr"),
        csv="results/distances.csv",
    params:
        options={"weights": config["distance"]["weights"], "geodesic": config["geodesic"]},
    log:
        "logs/distance_gather.log",
    benchmark:
        "benchmarks/distance_gather.tsv"
    script:
        "../scripts/gather_matrix.py"


rule figure_geodesics:
    input:
        faces="results/faces.zarr",
        scans="results/data/accepted.csv",
        table="results/data/scans.csv",
    output:
        same_png=report("results/figures/geodesic_same.png", caption="../report/geodesic.rst",
                        category="Geodesics"),
        same_pdf="results/figures/geodesic_same.pdf",
        different_png=report("results/figures/geodesic_different.png",
                             caption="../report/geodesic.rst", category="Geodesics"),
        different_pdf="results/figures/geodesic_different.pdf",
        deformation_png=report("results/figures/deformation.png",
                               caption="../report/deformation.rst", category="Geodesics"),
        deformation_pdf="results/figures/deformation.pdf",
    params:
        pairs=params_figure_pairs,
        steps=config["figures"]["path_steps"],
        weights=config["distance"]["weights"],
        geodesic=config["geodesic"],
    log:
        "logs/figures/geodesics.log",
    benchmark:
        "benchmarks/figures/geodesics.tsv"
    script:
        "../scripts/figure_geodesics.py"
