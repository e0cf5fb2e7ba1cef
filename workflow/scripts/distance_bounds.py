"""distance_bounds (distance.mode refine): the angle bound of d_H between all accepted scans."""

import numpy as np
from _helpers import geodesic_params, log_to, metric_or_weights, read_faces, read_table, \
    save_npz, step

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.workflow.refinement import bound_matrices  # noqa: E402

ids = read_table(smk.input.scans, all_text=True)["scan_id"].tolist()
faces = read_faces(smk.input.faces, ids)
with step("bounds", f"{len(ids)} scans"):
    out = bound_matrices(faces, metric_or_weights(smk, faces),
                         geodesic_params(smk.params.geodesic), workers=smk.threads)
save_npz(smk.output.bounds, ids=np.array(ids), **out)
print(f"bounds of {len(ids) * (len(ids) - 1) // 2} pairs")
