"""radial_block: per-curve elastic distances (R, C, K) of one block of pairs."""

from _helpers import block_faces, log_to, save_per_curve_block, step

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.io.store import read_radial_faces  # noqa: E402
from facegeo.workflow.radial import radial_block  # noqa: E402

rows, cols, faces_rows, faces_cols, block = block_faces(smk, read_radial_faces)
with step("elastic distances", block):
    per_curve = radial_block(faces_rows, faces_cols)
save_per_curve_block(smk, rows, cols, per_curve)
print(f"{block}: {len(rows)} x {len(cols)} faces x {per_curve.shape[-1]} curves")
