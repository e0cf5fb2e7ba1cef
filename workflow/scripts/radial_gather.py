"""radial_gather: the accepted scans' radial stores stacked into results/radial_faces.zarr
(their missing curves restored by the training faces' PCA model under radial.restore pca).
A scan accepted on its level curves whose radial curves failed stops the job, naming it."""

from _helpers import log_to, read_table, step

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.io.store import read_radial_face, write_radial_faces  # noqa: E402
from facegeo.workflow.radial import restore_faces  # noqa: E402
from facegeo.workflow.rejection import read_rejection  # noqa: E402

scans = read_table(smk.input.scans, all_text=True)
stores = dict(smk.params.stores)  # every scan id -> its radial store (or rejection marker)
with step("gather", str(smk.output.store)):
    failed = {s: read_rejection(stores[s]) for s in scans["scan_id"]}
    failed = {s: m for s, m in failed.items() if m is not None}
    if failed:
        raise RuntimeError("radial curves failed on accepted scans: " + "; ".join(
            f"{s} ({m['step']}: {m['reason']})" for s, m in failed.items()))
    faces = restore_faces([read_radial_face(stores[s]) for s in scans["scan_id"]],
                          smk.input.get("model"))
    write_radial_faces(smk.output.store, faces)
n_missing = sum(f.n_curves - f.n_valid for f in faces)
n_restored = sum(f.attrs["n_restored"]["total"] for f in faces)
print(f"{len(faces)} radial faces of {faces[0].n_curves} curves x {faces[0].n_samples} "
      f"points; {n_missing} curves missing in all, {n_restored} restored")
