# From the scans' frames to their facial curves (docs/method.md section 2):
#   max_level  one L for all scans (curves at level k must mean the same level on every face):
#              the configured number, or with "auto" the largest L that curves.auto_coverage
#              of the scans reach -> <cr>/canonical/max_level.json
#   curves     per scan, in batches like the frames: K levels up to L, N samples each ->
#              <cr>/curves/<scan>.zarr; levels beyond where a scan's curves break are missing
#              (valid = False); status table <cr>/batches/curves/<batch>.csv
#   accepted   (checkpoint) the scans every later step uses; <cr>/rejected.csv lists the
#              others (scan_id, step, reason), <cr>/levels.csv the valid levels per scan
#   gather     every accepted store stacked into <cr>/faces.zarr, with the scan table
# In a plain run <cr> is results/.


rule max_level:
    input:
        batches=input_frame_batches,
    output:
        json="{cr}/canonical/max_level.json",
    log:
        "logs/{cr}/max_level.log",
    benchmark:
        "benchmarks/{cr}/max_level.tsv"
    priority: PRIORITY["max_level"]
    params:
        summaries=params_frame_summaries,
        max_level=stage_param("curves", "curves", "max_level"),
        coverage=stage_param("curves", "curves", "auto_coverage"),
    script:
        "../scripts/max_level.py"


rule curves:
    input:
        unpack(input_curves_batch),
    output:
        status="{cr}/batches/curves/{batch}.csv",
    log:
        "logs/{cr}/curves/{batch}.log",
    benchmark:
        "benchmarks/{cr}/curves/{batch}.tsv"
    priority: PRIORITY["curves"]
    params:
        root=curves_root,
        frames_root=frames_root,
        rows=params_curves_rows,
        curves=stage_param("curves", "curves"),
        on_scan_error=stage_param("curves", "on_scan_error"),
    script:
        "../scripts/curves.py"


checkpoint accepted:
    input:
        batches=input_curve_batches,
        scans=scans_path,
    output:
        scans="{cr}/data/accepted.csv",
        rejected="{cr}/rejected.csv",
        levels="{cr}/levels.csv",
    log:
        "logs/{cr}/accepted.log",
    benchmark:
        "benchmarks/{cr}/accepted.tsv"
    priority: PRIORITY["accepted"]
    params:
        stores=params_curve_stores,
    script:
        "../scripts/accepted.py"


# gather_faces takes the accepted table as a plain input and every scan's store as a param
# (nothing from the checkpoint's .get()): a job whose params ask the checkpoint is re-created
# when the checkpoint finishes, and Snakemake (9.x) does not always schedule it then, so a
# run that changed the curves would go on with the old faces.zarr.
rule gather_faces:
    input:
        scans="{cr}/data/accepted.csv",
        table=scans_path,
        batches=input_curve_batches,
    output:
        store=directory("{cr}/faces.zarr"),
    log:
        "logs/{cr}/gather_faces.log",
    benchmark:
        "benchmarks/{cr}/gather_faces.tsv"
    priority: PRIORITY["gather_faces"]
    params:
        stores=params_curve_stores,
    script:
        "../scripts/gather_faces.py"


# The figures drawn from the faces, in one job (early: they need the faces only): the figure
# scan's curves and pre-processing, the geodesics of a same-person and a different-people pair
# and a deformation field; the geodesic path of the report's 3D view.


rule figure_faces:
    input:
        unpack(input_figure_scan),
        unpack(input_run_common),
    output:
        curves_png=report(
            "{rr}/figures/curves.png",
            caption="../report/curves.rst",
            category="Curves",
        ),
        curves_pdf="{rr}/figures/curves.pdf",
        preprocess_png=report(
            "{rr}/figures/preprocess.png",
            caption="../report/preprocess.rst",
            category="Curves",
        ),
        preprocess_pdf="{rr}/figures/preprocess.pdf",
        same_png=report(
            "{rr}/figures/geodesic_same.png",
            caption="../report/geodesic_same.rst",
            category="Geodesics",
        ),
        same_pdf="{rr}/figures/geodesic_same.pdf",
        different_png=report(
            "{rr}/figures/geodesic_different.png",
            caption="../report/geodesic_different.rst",
            category="Geodesics",
        ),
        different_pdf="{rr}/figures/geodesic_different.pdf",
        deformation_png=report(
            "{rr}/figures/deformation.png",
            caption="../report/deformation.rst",
            category="Geodesics",
        ),
        deformation_pdf="{rr}/figures/deformation.pdf",
        view_path="{rr}/figures/geodesic_view.npz",
    log:
        "logs/{rr}/figures/faces.log",
    benchmark:
        "benchmarks/{rr}/figures/faces.tsv"
    priority: PRIORITY["figure_faces"]
    params:
        pairs=params_figure_pairs,
        steps=stage_param("run", "figures", "path_steps"),
        weights=stage_param("run", "distance", "weights"),
        geodesic=stage_param("run", "geodesic"),
    script:
        "../scripts/figure_faces.py"
