"""kernels: compile the numba kernels once, before the jobs that use them
(facegeo.workflow.jobs.warm_kernels) -> the modules and the numba version (whether each was
compiled now or found compiled goes to the log, so that the output is the same either way)."""

from _helpers import log_to, write_json

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.workflow.jobs import warm_kernels  # noqa: E402

info = warm_kernels(bounds=bool(smk.params.bounds), decimate=bool(smk.params.decimate),
                    elastic=bool(smk.params.elastic))
write_json(smk.output.json, {"numba": info["numba"], "modules": sorted(info["modules"])})
