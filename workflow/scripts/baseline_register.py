"""baseline_register: one batch (baseline.registered.scans_per_job) of scans registered to the baseline's reference surface, and
their depth grids (facegeo.eval.registered.register).

The meshes are in their canonical frames or pre-processed poses, as baseline.init asks. A scan
whose frame was rejected (its mesh is a rejection marker) gets an all-invalid row (it is in no
gathered matrix); a scan that cannot be registered stops the job with an error naming it.
"""

import numpy as np
from _helpers import log_to, save_npz, step

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.eval.registered import Reference, params_from_options, register  # noqa: E402
from facegeo.io.meshes import read_mesh  # noqa: E402
from facegeo.workflow.rejection import read_rejection  # noqa: E402

icp_params, params = params_from_options(smk.params.options)
with np.load(smk.input.reference) as z:
    reference = Reference.from_arrays(z, name=str(smk.input.reference))
meshes = dict(smk.params.meshes)
ids = list(meshes)
g = reference.n_cells
depth, valid = np.zeros((len(ids), g)), np.zeros((len(ids), g), dtype=bool)
transforms = np.full((len(ids), 4, 4), np.nan)
rejected = np.zeros(len(ids), dtype=bool)
for k, scan in enumerate(ids):
    if read_rejection(meshes[scan]) is not None:
        rejected[k] = True
        continue
    with step("baseline (read mesh)", f"scan {scan}"):
        mesh = read_mesh(meshes[scan])
    r = register(mesh, reference, icp_params, params, name=scan)
    depth[k], valid[k], transforms[k] = r.z, r.valid, r.transform
save_npz(smk.output.batch, ids=np.array(ids, dtype=str), z=depth, valid=valid,
         transform=transforms, rejected=rejected)
cov = valid[~rejected].mean(axis=1) if (~rejected).any() else np.zeros(0)
print(f"registration batch {smk.wildcards.batch}: {len(ids)} scans ({int(rejected.sum())} rejected) registered "
      f"to the {reference.source} reference, init {icp_params.init}; coverage of its "
      f"{g} cells, min {cov.min() if len(cov) else float('nan'):.3f}")
