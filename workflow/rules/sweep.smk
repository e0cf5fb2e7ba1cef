# Sweeps (config key `sweep`, e.g. config/sweep.yaml): the whole pipeline once per combination
# of the listed parameter values, each in its own folder results/sweep/<param~value/...>/
# (a Paramspace), run as a separate Snakemake invocation on a config = this run's config with
# the combination's values; then one table and one figure of the recognition rates against
# each parameter.

from snakemake.utils import Paramspace

SWEEP = Paramspace(sweep_table(), filename_params=None)


rule sweep_run:
    output:
        summary=f"results/sweep/{SWEEP.wildcard_pattern}/results/recognition/summary.json",
    params:
        snakefile=os.path.join(workflow.basedir, "Snakefile"),
        values=params_sweep_values,
        base=sweep_base_config(),
        workdir=f"results/sweep/{SWEEP.wildcard_pattern}",
    threads: workflow.cores
    log:
        f"logs/sweep/{SWEEP.wildcard_pattern}.log",
    benchmark:
        f"benchmarks/sweep/{SWEEP.wildcard_pattern}.tsv"
    script:
        "../scripts/sweep_run.py"


rule sweep_gather:
    input:
        summaries=expand("results/sweep/{params}/results/recognition/summary.json",
                         params=SWEEP.instance_patterns),
    output:
        table="results/sweep/table.csv",
        png=report("results/sweep/sweep.png", caption="../report/sweep.rst", category="Sweep"),
        pdf="results/sweep/sweep.pdf",
    params:
        patterns=list(SWEEP.instance_patterns),
        parameters=list(SWEEP.columns),
    log:
        "logs/sweep/gather.log",
    benchmark:
        "benchmarks/sweep/gather.tsv"
    script:
        "../scripts/sweep_gather.py"
