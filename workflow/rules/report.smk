# The self-contained HTML report: headline numbers and rank-1 per expression first, faces in
# 3D (a scan with its curves, a geodesic with a slider, a Karcher mean beside its samples),
# the figures, what failed and what it cost, provenance, and the config used (collapsed).
# Beside it, results/inputs_sha256.csv: every input scan's SHA-256 (rejected ones included).


rule report:
    input:
        unpack(input_report_views),
        summary="results/recognition/summary.json",
        figures=input_report_figures,
        scans="results/data/scans.csv",
        ranks="results/recognition/ranks.csv",
        faces="results/faces.zarr",
        rejected="results/rejected.csv",
        levels="results/levels.csv",
    output:
        html="results/report.html",
        inputs="results/inputs_sha256.csv",
    params:
        config=config,
        captions=report_captions,
        pairs=params_figure_pairs,
        members=params_figure_subject_members,
        weights=config["distance"]["weights"],
        geodesic=config["geodesic"],
        benchmarks=params_benchmark_patterns,
    log:
        "logs/report.log",
    benchmark:
        "benchmarks/report.tsv"
    script:
        "../scripts/report.py"
