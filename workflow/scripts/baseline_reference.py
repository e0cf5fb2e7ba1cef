"""baseline_reference: the registered baseline's reference surface (facegeo.eval.registered).

Built from every scan's canonical mesh whose frame was not rejected (a rejection marker is
skipped): the data set's mean shape, or the scan that baseline.registered.reference names.
"""

from _helpers import log_to, save_npz, step

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.core.errors import ConfigError  # noqa: E402
from facegeo.eval.registered import (build_reference, params_from_options,  # noqa: E402
                                     reference_scans)
from facegeo.io.meshes import read_mesh  # noqa: E402
from facegeo.workflow.rejection import read_rejection  # noqa: E402

icp_params, params = params_from_options(smk.params.options)
paths = dict(smk.params.meshes)
if params.reference is not None:
    if params.reference not in paths:
        raise ConfigError(f"config baseline.registered.reference: scan {params.reference!r} is "
                          f"not in the scan table")
    if read_rejection(paths[params.reference]) is not None:
        raise ConfigError(f"config baseline.registered.reference: scan {params.reference!r} "
                          f"was rejected before its canonical frame: "
                          f"{read_rejection(paths[params.reference])}")
    chosen = [params.reference]
else:
    # the mean is made of at most reference_scans scans: only those are read
    chosen = reference_scans(sorted(s for s, p in paths.items() if read_rejection(p) is None),
                             params.reference_scans)
meshes = {}
for scan in chosen:
    with step("baseline reference (read mesh)", f"scan {scan}"):
        meshes[scan] = read_mesh(paths[scan])
with step("baseline reference", f"{len(meshes)} scans"):
    reference = build_reference(meshes, params, icp_params)
save_npz(smk.output.reference, **reference.arrays())
print(f"reference {reference.source}: {reference.n_cells} cells of {reference.spacing} mm from "
      f"{len(reference.scans)} scans; change of the mean per round (mm): "
      f"{[round(float(h), 4) for h in reference.history]}")
