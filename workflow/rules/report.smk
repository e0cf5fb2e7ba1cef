# The self-contained HTML report: headline numbers, the config used, every figure embedded.


rule report:
    input:
        summary="results/recognition/summary.json",
        figures=input_report_figures,
    output:
        html="results/report.html",
    params:
        config=config,
        captions=report_captions,
    log:
        "logs/report.log",
    benchmark:
        "benchmarks/report.tsv"
    script:
        "../scripts/report.py"
