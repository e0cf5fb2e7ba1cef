# The data set: a checkpoint, because the scan ids of a generated data set exist only once it
# is generated; downstream rules read them through `scans()` (common.smk).

if DATASET["kind"] == "folder":

    checkpoint data:
        input:
            manifest=DATASET["manifest"],
        output:
            scans="results/data/scans.csv",
        log:
            "logs/data.log",
        benchmark:
            "benchmarks/data.tsv"
        script:
            "../scripts/data_folder.py"

else:

    checkpoint data:
        input:
            model=input_model,
        output:
            scans="results/data/scans.csv",
            generated=directory("results/data/generated"),
        params:
            dataset=DATASET,
        log:
            "logs/data.log",
        benchmark:
            "benchmarks/data.tsv"
        script:
            "../scripts/data_generate.py"


rule preprocess:
    input:
        scan=input_scan_file,
    output:
        mesh="results/preprocessed/{scan}.ply",
        summary="results/preprocessed/{scan}.json",
    params:
        options=config["preprocess"],
        units=params_units,
        on_scan_error=config["on_scan_error"],
    log:
        "logs/preprocess/{scan}.log",
    benchmark:
        "benchmarks/preprocess/{scan}.tsv"
    script:
        "../scripts/preprocess.py"
