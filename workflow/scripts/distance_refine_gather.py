"""distance_refine_gather (distance.mode refine): the refinement with the chunks' exact
distances -> one block over all accepted scans (for the matrix gather), the refined pairs and
the record."""

import numpy as np
from _helpers import geodesic_params, log_to, metric_or_weights, read_faces, read_table, \
    refine_transforms, save_npz, step, write_csv, write_json

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.workflow.refinement import PARTS, exact_parts, gather  # noqa: E402

scans = read_table(smk.input.scans, all_text=True)
all_scans = read_table(smk.input.table, all_text=True)
ids = scans["scan_id"].tolist()
with np.load(smk.input.bounds) as z:
    if z["ids"].tolist() != ids:
        raise RuntimeError(f"{smk.input.bounds}: bounds of other scans than {smk.input.scans}")
    bounds = {k: z[k] for k in (*PARTS, "levels_used")}
parts = {p: [] for p in ("pairs", *PARTS)}
for path in smk.input.chunks:
    with np.load(path) as z:
        for p in parts:
            parts[p].append(z[p])
computed = {p: np.concatenate(v) if v else np.zeros((0, 2) if p == "pairs" else 0)
            for p, v in parts.items()}
faces = read_faces(smk.input.faces, ids)
with step("refine", str(smk.output.block)):
    matrices, refined, record = gather(
        bounds, scans, all_scans, computed,
        exact_parts(faces, metric_or_weights(smk, faces), geodesic_params(smk.params.geodesic)),
        gallery_expression=smk.params.gallery_expression,
        far_target=float(smk.params.far_target), transforms=refine_transforms(smk, ids))
save_npz(smk.output.block, rows=np.array(ids), cols=np.array(ids), **matrices)
write_csv(smk.output.pairs, refined)
write_json(smk.output.record, record)
print(f"{record['refined']} of {record['pairs']} pairs refined "
      f"({record['computed_in_gather']} computed here), ratio {record['ratio']:.6f}")
