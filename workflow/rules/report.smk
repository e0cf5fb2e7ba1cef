# The self-contained HTML report: headline numbers and rank-1 per expression first, faces in
# 3D (a scan with its curves, a geodesic with a slider, a Karcher mean beside its samples),
# the figures, what failed and what it cost, provenance, and the config used (collapsed).
# Beside it, results/inputs_sha256.csv: every input scan's SHA-256 (rejected ones included).


rule report:
    input:
        unpack(input_report_views),
        summary="{rr}/recognition/summary.json",
        figures=input_report_figures,
        scans=scans_path,
        ranks="{rr}/recognition/ranks.csv",
        faces=input_faces,
        rejected=input_rejected,
        levels=input_levels,
        view_path="{rr}/figures/geodesic_view.npz",
    output:
        html="{rr}/report.html",
        inputs="{rr}/inputs_sha256.csv",
    log:
        "logs/{rr}/report.log",
    benchmark:
        "benchmarks/{rr}/report.tsv"
    params:
        config=run_config,
        captions=report_captions,
        pairs=params_figure_pairs,
        members=params_figure_subject_members,
        view_mean=figure_subject_mean,
        benchmarks=params_benchmark_patterns,
    script:
        "../scripts/report.py"
