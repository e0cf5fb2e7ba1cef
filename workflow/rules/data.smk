# The data set: a checkpoint, because the scan ids of a generated data set exist only once it
# is generated; downstream rules read them through `scans()` (common.smk).
# Then the per-scan stages that need nothing but the scan, in batches of scans_per_job scans
# per job (facegeo.workflow.jobs; a per-scan job would spend more on start-up than on work):
#   frames   pre-processing (units to mm, cleaning, hole filling, a regular mesh), then the
#            nose tip, symmetry plane, canonical frame, surface distance from the tip, and the
#            largest level at which every level set is still one closed loop. Per scan:
#            <fr>/preprocessed/<scan>.ply|json and <fr>/canonical/<scan>.ply|npz|json; the
#            batch's status table <fr>/batches/frames/<batch>.csv is the tracked output.
# A scan that fails is rejected (on_scan_error: reject): its outputs become rejection
# markers (facegeo.workflow.rejection), later stages pass them on, and the run goes on.

if DATASET["kind"] == "folder":

    checkpoint data:
        input:
            manifest=input_manifest,
        output:
            scans="{fr}/data/scans.csv",
        log:
            "logs/{fr}/data.log",
        benchmark:
            "benchmarks/{fr}/data.tsv"
        priority: PRIORITY["data"]
        script:
            "../scripts/data_folder.py"

else:

    checkpoint data:
        input:
            model=input_model,
        output:
            scans="{fr}/data/scans.csv",
            generated=directory("{fr}/data/generated"),
        log:
            "logs/{fr}/data.log",
        benchmark:
            "benchmarks/{fr}/data.tsv"
        priority: PRIORITY["data"]
        params:
            dataset=stage_param("frames", "dataset"),
        script:
            "../scripts/data_generate.py"


rule frames:
    input:
        scans="{fr}/data/scans.csv",
        sources=input_batch_sources,
    output:
        status="{fr}/batches/frames/{batch}.csv",
    log:
        "logs/{fr}/frames/{batch}.log",
    benchmark:
        "benchmarks/{fr}/frames/{batch}.tsv"
    priority: PRIORITY["frames"]
    params:
        root=frames_root,
        rows=params_frames_rows,
        preprocess=stage_param("frames", "preprocess"),
        distance=stage_param("frames", "curves", "distance"),
        safety=stage_param("frames", "curves", "safety"),
        on_scan_error=stage_param("frames", "on_scan_error"),
        max_file_mib=stage_param("frames", "dataset", "max_file_mib"),
    script:
        "../scripts/frames.py"
