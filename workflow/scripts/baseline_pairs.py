"""baseline_pairs: RMS depth differences of every pair of registered scans
(facegeo.eval.registered.pair_matrix, matrix products on one BLAS thread) -> one block of
every scan by every scan, in the format of the pairwise ICP blocks (rows, cols, total); a scan
whose frame was rejected gets NaN."""

import numpy as np
from _helpers import log_to, save_npz, step

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from threadpoolctl import threadpool_limits  # noqa: E402

from facegeo.eval.registered import Reference, pair_matrix  # noqa: E402

with np.load(smk.input.reference) as z:
    reference = Reference.from_arrays(z, name=str(smk.input.reference))
ids, depth, valid, rejected = [], [], [], []
for path in smk.input.batches:
    with np.load(path) as z:
        ids += z["ids"].tolist()
        depth.append(z["z"])
        valid.append(z["valid"])
        rejected.append(z["rejected"])
depth, valid, rejected = np.concatenate(depth), np.concatenate(valid), np.concatenate(rejected)
keep = np.flatnonzero(~rejected)
total = np.full((len(ids), len(ids)), np.nan)
with step("baseline distances", f"{len(keep)} registered scans"), threadpool_limits(1):
    total[np.ix_(keep, keep)] = pair_matrix(depth[keep], valid[keep], reference.z)
save_npz(smk.output.block, rows=np.array(ids, dtype=str), cols=np.array(ids, dtype=str),
         total=total)
print(f"{len(ids)} scans ({int(rejected.sum())} rejected): {len(keep) * (len(keep) - 1) // 2} "
      f"pairs over {reference.n_cells} cells")
