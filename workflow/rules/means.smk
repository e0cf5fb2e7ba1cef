# Karcher means (method.md section 5): one per subject, one of all subjects' means, and for
# the karcher recognition method one per scan of its subject's other scans (leave one out, so
# that no probe takes part in the mean it is compared with).


rule mean_subject:
    input:
        faces="results/faces.zarr",
        scans="results/data/accepted.csv",
        table="results/data/scans.csv",
        metric=input_metric,
    output:
        store=directory("results/means/{subject}.zarr"),
        mesh="results/means/{subject}.ply",
        summary="results/means/{subject}.json",
    params:
        members=params_subject_members,
        label=params_subject_label,
        karcher=config["karcher"],
        weights=config["distance"]["weights"],
        geodesic=config["geodesic"],
    log:
        "logs/means/{subject}.log",
    benchmark:
        "benchmarks/means/{subject}.tsv"
    script:
        "../scripts/mean.py"


rule mean_loo:
    input:
        faces="results/faces.zarr",
        scans="results/data/accepted.csv",
        table="results/data/scans.csv",
        metric=input_metric,
    output:
        store=directory("results/means/loo/{scan}.zarr"),
        mesh="results/means/loo/{scan}.ply",
        summary="results/means/loo/{scan}.json",
    params:
        members=params_loo_members,
        label=params_loo_label,
        karcher=config["karcher"],
        weights=config["distance"]["weights"],
        geodesic=config["geodesic"],
    log:
        "logs/means/loo/{scan}.log",
    benchmark:
        "benchmarks/means/loo/{scan}.tsv"
    script:
        "../scripts/mean.py"


rule mean_all:
    input:
        stores=input_subject_means,
        metric=input_metric,
    output:
        store=directory("results/means/_all.zarr"),
        mesh="results/means/_all.ply",
        summary="results/means/_all.json",
    params:
        members=None,
        label="mean of all subjects' means",
        karcher=config["karcher"],
        weights=config["distance"]["weights"],
        geodesic=config["geodesic"],
    log:
        "logs/means/_all.log",
    benchmark:
        "benchmarks/means/_all.tsv"
    script:
        "../scripts/mean.py"


rule karcher_distances:
    input:
        faces="results/faces.zarr",
        scans="results/data/accepted.csv",
        table="results/data/scans.csv",
        means=input_subject_means,
        loo=input_loo_means,
        metric=input_metric,
    output:
        csv="results/recognition/karcher_distances.csv",
    params:
        weights=config["distance"]["weights"],
        geodesic=config["geodesic"],
    log:
        "logs/karcher_distances.log",
    benchmark:
        "benchmarks/karcher_distances.tsv"
    script:
        "../scripts/karcher_distances.py"


rule figure_means:
    input:
        faces="results/faces.zarr",
        scans="results/data/accepted.csv",
        table="results/data/scans.csv",
        subject_mean=input_figure_subject_mean,
        means=input_subject_means,
        all_mean="results/means/_all.zarr",
    output:
        subject_png=report("results/figures/mean_subject.png", caption="../report/means.rst",
                           category="Karcher means"),
        subject_pdf="results/figures/mean_subject.pdf",
        all_png=report("results/figures/mean_all.png", caption="../report/means.rst",
                       category="Karcher means"),
        all_pdf="results/figures/mean_all.pdf",
    params:
        members=params_figure_subject_members,
    log:
        "logs/figures/means.log",
    benchmark:
        "benchmarks/figures/means.tsv"
    script:
        "../scripts/figure_means.py"
