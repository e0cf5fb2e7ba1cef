# From a pre-processed scan to its facial curves (method.md section 2):
#   frame      per scan: nose tip, symmetry plane, canonical frame; surface distance from the
#              tip; the largest level at which every level set is still one closed loop
#   max_level  one L for all scans (curves at level k must mean the same level on every face):
#              the configured number, or with "auto" the largest L that curves.auto_coverage
#              (95%) of the scans reach
#   curves     per scan: K levels up to L, N samples each -> results/curves/{scan}.zarr;
#              levels beyond where a scan's curves break are missing (valid = False)
#   accepted   (checkpoint) the scans every later step uses; results/rejected.csv lists the
#              others (scan_id, step, reason), results/levels.csv the valid levels per scan
#   gather     every accepted store stacked into results/faces.zarr, with the scan table
#
# Per-scan jobs never fail on one bad scan (on_scan_error: reject): they write rejection
# markers as their outputs (facegeo.rejection), which later per-scan jobs pass on.


rule frame:
    input:
        mesh="results/preprocessed/{scan}.ply",
        preprocess="results/preprocessed/{scan}.json",
        scans="results/data/scans.csv",
    output:
        mesh="results/canonical/{scan}.ply",
        arrays="results/canonical/{scan}.npz",
        summary="results/canonical/{scan}.json",
    params:
        on_scan_error=config["on_scan_error"],
        nose_tip=params_nose_tip,
        distance=config["curves"]["distance"],
        safety=config["curves"]["safety"],
    log:
        "logs/frame/{scan}.log",
    benchmark:
        "benchmarks/frame/{scan}.tsv"
    script:
        "../scripts/frame.py"


rule max_level:
    input:
        summaries=input_all_frames,
    output:
        json="results/canonical/max_level.json",
    params:
        max_level=config["curves"]["max_level"],
        coverage=config["curves"]["auto_coverage"],
    log:
        "logs/max_level.log",
    benchmark:
        "benchmarks/max_level.tsv"
    script:
        "../scripts/max_level.py"


rule curves:
    input:
        mesh="results/canonical/{scan}.ply",
        arrays="results/canonical/{scan}.npz",
        summary="results/canonical/{scan}.json",
        preprocess="results/preprocessed/{scan}.json",
        max_level="results/canonical/max_level.json",
        source=input_scan_file,
        scans="results/data/scans.csv",
    output:
        store=directory("results/curves/{scan}.zarr"),
    params:
        on_scan_error=config["on_scan_error"],
        scan=params_scan_row,
        curves=config["curves"],
    log:
        "logs/curves/{scan}.log",
    benchmark:
        "benchmarks/curves/{scan}.tsv"
    script:
        "../scripts/curves.py"


checkpoint accepted:
    input:
        stores=input_all_curves,
        scans="results/data/scans.csv",
    output:
        scans="results/data/accepted.csv",
        rejected="results/rejected.csv",
        levels="results/levels.csv",
    log:
        "logs/accepted.log",
    benchmark:
        "benchmarks/accepted.tsv"
    script:
        "../scripts/accepted.py"


rule gather_faces:
    input:
        stores=input_accepted_curves,
        scans="results/data/accepted.csv",
        table="results/data/scans.csv",
    output:
        store=directory("results/faces.zarr"),
    log:
        "logs/gather_faces.log",
    benchmark:
        "benchmarks/gather_faces.tsv"
    script:
        "../scripts/gather_faces.py"


rule figure_scan:
    input:
        unpack(input_figure_scan),
    output:
        curves_png=report("results/figures/curves.png", caption="../report/curves.rst",
                          category="Curves"),
        curves_pdf="results/figures/curves.pdf",
        preprocess_png=report("results/figures/preprocess.png",
                              caption="../report/preprocess.rst", category="Curves"),
        preprocess_pdf="results/figures/preprocess.pdf",
    log:
        "logs/figures/scan.log",
    benchmark:
        "benchmarks/figures/scan.tsv"
    script:
        "../scripts/figure_scan.py"
