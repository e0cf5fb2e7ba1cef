"""elastic_block: per-level closed elastic distances (R, C, K) of one block of pairs
(facegeo.geometry.elastic_levels)."""

import numpy as np
from _helpers import log_to, read_faces, save_npz, step

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.geometry.elastic_levels import elastic_level_block  # noqa: E402

rows, cols = list(smk.params.rows), list(smk.params.cols)
ids = sorted(set(rows) | set(cols))
faces = dict(zip(ids, read_faces(smk.input.faces, ids)))
block = f"block {smk.wildcards.row}_{smk.wildcards.col}"
with step("elastic level distances", block):
    per_curve = elastic_level_block([faces[s] for s in rows], [faces[s] for s in cols])
save_npz(smk.output.block, rows=np.array(rows), cols=np.array(cols), per_curve=per_curve)
print(f"{block}: {len(rows)} x {len(cols)} faces x {per_curve.shape[-1]} levels")
