# Recognition: identification (gallery: one neutral scan per subject) and verification (all
# pairs) for every distance available, and figures comparing them.


rule recognition:
    input:
        unpack(input_recognition),
    output:
        summary="results/recognition/summary.json",
        cmc="results/recognition/cmc.csv",
        roc="results/recognition/roc.csv",
        ranks="results/recognition/ranks.csv",
    params:
        gallery_expression=config["recognition"]["gallery_expression"],
        far_target=config["recognition"]["far_target"],
    log:
        "logs/recognition.log",
    benchmark:
        "benchmarks/recognition.tsv"
    script:
        "../scripts/recognition.py"


rule figure_distance_matrix:
    input:
        store=input_matrix_store,
    output:
        png=report("results/figures/distance_matrix_{method}.png",
                   caption="../report/distance_matrix.rst", category="Distances",
                   labels={"method": "{method}"}),
        pdf="results/figures/distance_matrix_{method}.pdf",
    params:
        expressions=DATASET["expressions"],
    log:
        "logs/figures/distance_matrix_{method}.log",
    benchmark:
        "benchmarks/figures/distance_matrix_{method}.tsv"
    script:
        "../scripts/figure_distance_matrix.py"


rule figure_recognition:
    input:
        summary="results/recognition/summary.json",
        cmc="results/recognition/cmc.csv",
        roc="results/recognition/roc.csv",
    output:
        cmc_png=report("results/figures/cmc.png", caption="../report/cmc.rst",
                       category="Recognition"),
        cmc_pdf="results/figures/cmc.pdf",
        roc_png=report("results/figures/roc.png", caption="../report/roc.rst",
                       category="Recognition"),
        roc_pdf="results/figures/roc.pdf",
    log:
        "logs/figures/recognition.log",
    benchmark:
        "benchmarks/figures/recognition.tsv"
    script:
        "../scripts/figure_recognition.py"
