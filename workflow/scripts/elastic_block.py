"""elastic_block: per-level closed elastic distances (R, C, K) of one block of pairs
(facegeo.geometry.elastic_levels)."""

from _helpers import block_faces, log_to, save_per_curve_block, step

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.geometry.elastic_levels import elastic_level_block  # noqa: E402

rows, cols, faces_rows, faces_cols, block = block_faces(smk)
with step("elastic level distances", block):
    per_curve = elastic_level_block(faces_rows, faces_cols)
save_per_curve_block(smk, rows, cols, per_curve)
print(f"{block}: {len(rows)} x {len(cols)} faces x {per_curve.shape[-1]} levels")
