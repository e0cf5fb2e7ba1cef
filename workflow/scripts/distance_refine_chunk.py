"""distance_refine_chunk (distance.mode refine): exact distances of one chunk of planned pairs."""

import numpy as np
from _helpers import geodesic_params, log_to, metric_or_weights, read_faces, read_table, \
    save_npz, step

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.workflow.refinement import PARTS, exact_parts  # noqa: E402

ids = read_table(smk.input.scans, all_text=True)["scan_id"].tolist()
k = int(smk.wildcards.chunk)
with np.load(smk.input.plan) as z:
    pairs = z["pairs"][k * int(smk.params.chunk):(k + 1) * int(smk.params.chunk)]
pairs = pairs.reshape(-1, 2)
got = {p: np.zeros(0) for p in PARTS}
if len(pairs):
    used = np.unique(pairs)
    faces = read_faces(smk.input.faces, [ids[i] for i in used])
    with step("exact distances", f"chunk {k}"):
        got = exact_parts(faces, metric_or_weights(smk, faces),
                          geodesic_params(smk.params.geodesic))(np.searchsorted(used, pairs))
save_npz(smk.output.chunk, pairs=pairs, **{p: got[p] for p in PARTS})
print(f"chunk {k}: {len(pairs)} pairs")
