# facegeo: from 3D face scans to a recognition report (Samir et al., IJCV 2009).
#
#   snakemake --cores all                          # default config: synthetic faces
#   snakemake --cores all --configfile my.yaml     # e.g. dataset: {kind: folder, manifest: ...}
#   snakemake --cores 2 --configfile config/smoke.yaml
#   snakemake --profile workflow/profiles/slurm    # on a Slurm cluster
#
# Config holds experiment parameters only; workflow/schemas/config.schema.yaml documents every
# key and its default.

import os

from snakemake.utils import min_version

from facegeo.workflow.schedule import PRIORITY, shared_threads

min_version("9.0")


# The default config sits beside this file, so that `--directory` runs elsewhere still find it;
# a --configfile is merged over it.
configfile: os.path.join(workflow.basedir, "config", "config.yaml")


report: "workflow/report/workflow.rst"


include: "workflow/rules/common.smk"
include: "workflow/rules/kernels.smk"
include: "workflow/rules/data.smk"
include: "workflow/rules/curves.smk"
include: "workflow/rules/distances.smk"
include: "workflow/rules/metric.smk"
include: "workflow/rules/radial.smk"
include: "workflow/rules/means.smk"
include: "workflow/rules/baseline.smk"
include: "workflow/rules/recognition.smk"
include: "workflow/rules/report.smk"


if "sweep" in config:

    include: "workflow/rules/sweep.smk"


localrules:
    all,


rule all:
    default_target: True
    input:
        final_outputs,
        kernels=rules.kernels.output.json,
