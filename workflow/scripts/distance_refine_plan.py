"""distance_refine_plan (distance.mode refine): the pairs the refinement will most likely
need, in chunks of at most distance.refine_pairs pairs."""

import numpy as np
from _helpers import log_to, read_table, refine_transforms, save_npz, step

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.workflow.refinement import chunk_pairs, plan_pairs  # noqa: E402

scans = read_table(smk.input.scans, all_text=True)
all_scans = read_table(smk.input.table, all_text=True)
with np.load(smk.input.bounds) as z:
    bound = z["total"]
with step("plan", str(smk.output.plan)):
    pairs = plan_pairs(bound, scans, all_scans,
                       gallery_expression=smk.params.gallery_expression,
                       far_target=float(smk.params.far_target),
                       transforms=refine_transforms(smk, scans["scan_id"].tolist()))
chunks = chunk_pairs(len(pairs), smk.params.chunk)
save_npz(smk.output.plan, pairs=pairs, chunks=np.array(chunks))
print(f"{len(pairs)} of {len(scans) * (len(scans) - 1) // 2} pairs planned, {chunks} chunks")
