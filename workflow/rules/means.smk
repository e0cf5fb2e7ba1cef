# Karcher means (docs/method.md section 5): one per subject, one of all subjects' means, and for
# the karcher recognition method one per scan of its subject's other scans (leave one out, so
# that no probe takes part in the mean it is compared with). A job computes the means of a
# batch of subjects (karcher.subjects_per_job), each subject in its own files:
#   mean_subject  <rr>/means/<subject>.zarr|ply|json; status table <rr>/batches/means/<batch>.csv
#   mean_loo      <rr>/means/loo/<subject>/<scan>.zarr|ply|json (subjects of 2 or more scans);
#                 status table <rr>/batches/means_loo/<batch>.csv
#   karcher_batch the scans of a batch of mean_loo against every subject's mean (their own
#                 subject's: their leave-one-out mean) -> <rr>/recognition/karcher/<batch>.csv
#   karcher_distances  the batches' tables in scan order -> <rr>/recognition/karcher_distances.csv
# The rules that read the means depend on the status tables.


rule mean_subject:
    input:
        unpack(input_run_common_metric),
    output:
        status="{rr}/batches/means/{batch}.csv",
    log:
        "logs/{rr}/means/batches/{batch}.log",
    benchmark:
        "benchmarks/{rr}/means/batches/{batch}.tsv"
    priority: PRIORITY["mean_subject"]
    params:
        subjects=params_mean_batch,
        karcher=stage_param("run", "karcher"),
        weights=stage_param("run", "distance", "weights"),
        geodesic=stage_param("run", "geodesic"),
    script:
        "../scripts/mean_subjects.py"


rule mean_loo:
    input:
        unpack(input_run_common_metric),
    output:
        status="{rr}/batches/means_loo/{batch}.csv",
    log:
        "logs/{rr}/means/loo/batches/{batch}.log",
    benchmark:
        "benchmarks/{rr}/means/loo/batches/{batch}.tsv"
    priority: PRIORITY["mean_loo"]
    params:
        subjects=params_loo_batch,
        karcher=stage_param("run", "karcher"),
        weights=stage_param("run", "distance", "weights"),
        geodesic=stage_param("run", "geodesic"),
    script:
        "../scripts/mean_loo.py"


rule mean_all:
    input:
        unpack(input_metric),
        batches=input_mean_batches,
        scans=accepted_path,
    output:
        store=directory("{rr}/means/_all.zarr"),
        mesh="{rr}/means/_all.ply",
        summary="{rr}/means/_all.json",
    log:
        "logs/{rr}/means/_all.log",
    benchmark:
        "benchmarks/{rr}/means/_all.tsv"
    priority: PRIORITY["mean_all"]
    params:
        stores=params_subject_means,
        label="mean of all subjects' means",
        karcher=stage_param("run", "karcher"),
        weights=stage_param("run", "distance", "weights"),
        geodesic=stage_param("run", "geodesic"),
    script:
        "../scripts/mean.py"


rule karcher_batch:
    input:
        unpack(input_run_common_metric),
        means=input_mean_batches,
        loo="{rr}/batches/means_loo/{batch}.csv",
    output:
        csv="{rr}/recognition/karcher/{batch}.csv",
    log:
        "logs/{rr}/karcher/{batch}.log",
    benchmark:
        "benchmarks/{rr}/karcher/{batch}.tsv"
    priority: PRIORITY["karcher_batch"]
    params:
        means=params_subject_means,
        loo=params_loo_batch_means,
        weights=stage_param("run", "distance", "weights"),
        geodesic=stage_param("run", "geodesic"),
    script:
        "../scripts/karcher_batch.py"


rule karcher_distances:
    input:
        batches=input_karcher_batches,
        scans=accepted_path,
    output:
        csv="{rr}/recognition/karcher_distances.csv",
    log:
        "logs/{rr}/karcher_distances.log",
    benchmark:
        "benchmarks/{rr}/karcher_distances.tsv"
    priority: PRIORITY["karcher_distances"]
    params:
        subjects=subjects,
    script:
        "../scripts/karcher_distances.py"


rule figure_means:
    input:
        unpack(input_run_common),
        means=input_mean_batches,
        all_mean="{rr}/means/_all.zarr",
    output:
        subject_png=report(
            "{rr}/figures/mean_subject.png",
            caption="../report/mean_subject.rst",
            category="Karcher means",
        ),
        subject_pdf="{rr}/figures/mean_subject.pdf",
        all_png=report(
            "{rr}/figures/mean_all.png",
            caption="../report/mean_all.rst",
            category="Karcher means",
        ),
        all_pdf="{rr}/figures/mean_all.pdf",
    log:
        "logs/{rr}/figures/means.log",
    benchmark:
        "benchmarks/{rr}/figures/means.tsv"
    params:
        members=params_figure_subject_members,
        subject_mean=figure_subject_mean,
        means=params_subject_means,
    script:
        "../scripts/figure_means.py"
