# Recognition: identification (gallery: one neutral scan per subject) and verification (all
# pairs) for every distance available, and figures comparing them.


rule recognition:
    input:
        unpack(input_recognition),
    output:
        summary="{rr}/recognition/summary.json",
        cmc="{rr}/recognition/cmc.csv",
        roc="{rr}/recognition/roc.csv",
        ranks="{rr}/recognition/ranks.csv",
    log:
        "logs/{rr}/recognition.log",
    benchmark:
        "benchmarks/{rr}/recognition.tsv"
    priority: PRIORITY["recognition"]
    params:
        gallery_expression=stage_param("run", "recognition", "gallery_expression"),
        config=run_config,
        far_target=stage_param("run", "recognition", "far_target"),
    script:
        "../scripts/recognition.py"


# The distance matrices of the paper's metric and of ICP, in one job (the fitted metric's is
# drawn beside its weights: figure_metric, workflow/rules/metric.smk).


rule figure_distance_matrices:
    input:
        paper="{rr}/distances.zarr",
        icp="{rr}/baseline.zarr",
    output:
        paper_png=report(
            "{rr}/figures/distance_matrix_paper.png",
            caption="../report/distance_matrix_paper.rst",
            category="Distances",
            labels={"method": "paper"},
        ),
        paper_pdf="{rr}/figures/distance_matrix_paper.pdf",
        icp_png=report(
            "{rr}/figures/distance_matrix_icp.png",
            caption="../report/distance_matrix_icp.rst",
            category="Distances",
            labels={"method": "icp"},
        ),
        icp_pdf="{rr}/figures/distance_matrix_icp.pdf",
    log:
        "logs/{rr}/figures/distance_matrices.log",
    benchmark:
        "benchmarks/{rr}/figures/distance_matrices.tsv"
    params:
        methods=["paper", "icp"],
        expressions=params_expressions,
    script:
        "../scripts/figure_distance_matrix.py"


rule figure_recognition:
    input:
        summary="{rr}/recognition/summary.json",
        cmc="{rr}/recognition/cmc.csv",
        roc="{rr}/recognition/roc.csv",
    output:
        cmc_png=report(
            "{rr}/figures/cmc.png", caption="../report/cmc.rst", category="Recognition"
        ),
        cmc_pdf="{rr}/figures/cmc.pdf",
        roc_png=report(
            "{rr}/figures/roc.png", caption="../report/roc.rst", category="Recognition"
        ),
        roc_pdf="{rr}/figures/roc.pdf",
    log:
        "logs/{rr}/figures/recognition.log",
    benchmark:
        "benchmarks/{rr}/figures/recognition.tsv"
    script:
        "../scripts/figure_recognition.py"
