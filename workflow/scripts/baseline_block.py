"""baseline_block: ICP baseline distances of one block of rows x columns.

Every mesh of the block is read and prepared (trees, subsample, normals) once; the meshes are
in their canonical frames or pre-processed poses, as baseline.init asks (input function).
"""

from pathlib import Path

import numpy as np
from _helpers import log_to, save_npz, step

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.baseline import BaselineParams, block_distances, prepare  # noqa: E402
from facegeo.io import read_mesh  # noqa: E402

options = dict(smk.params.options)
options.pop("block_size", None)
params = BaselineParams(**options)
by_id = {Path(p).stem: p for p in smk.input.meshes}
prepared = {}
for scan in sorted(set(smk.params.rows) | set(smk.params.cols)):
    with step("baseline (read and prepare mesh)", f"scan {scan}"):
        prepared[scan] = prepare(read_mesh(by_id[scan]), params)
block = f"block {smk.wildcards.row}_{smk.wildcards.col}"
with step("baseline distances", block):
    values = block_distances([prepared[s] for s in smk.params.rows],
                             [prepared[s] for s in smk.params.cols], params,
                             row_ids=smk.params.rows, col_ids=smk.params.cols)
save_npz(smk.output.block, rows=np.array(smk.params.rows), cols=np.array(smk.params.cols),
         total=values)
print(f"{block}: {values.shape[0]} x {values.shape[1]} pairs, init {params.init}, "
      f"{params.max_points} ICP points")
