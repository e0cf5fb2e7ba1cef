"""gather_faces: every curve store stacked into results/faces.zarr with the scan table."""

from _helpers import log_to, read_table, step, write_faces

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.io.store import read_face  # noqa: E402

scans = read_table(smk.input.scans, all_text=True)
stores = dict(smk.params.stores)  # every scan id -> its curve store (or rejection marker)
with step("gather", str(smk.output.store)):
    faces = [read_face(stores[s]) for s in scans["scan_id"]]
    write_faces(smk.output.store, faces)
print(f"{len(faces)} faces, velocity {faces[0].velocity.shape}")
