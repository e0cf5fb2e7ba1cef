"""radial_matrix: the radial face distances (equal or fitted per-angle weights) from the
per-curve blocks -> one Zarr matrix store (total, curves_used), a band of rows at a time."""

from functools import partial

import numpy as np
from _helpers import log_to, read_table, step

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.eval.radial_metric import read_radial_metric  # noqa: E402
from facegeo.eval.recognition import assemble_symmetric_into  # noqa: E402
from facegeo.io.store import create_matrices  # noqa: E402
from facegeo.workflow.radial import combine_block  # noqa: E402

scans = read_table(smk.input.scans, all_text=True)
ids = scans["scan_id"].tolist()
metric = read_radial_metric(smk.input.metric)[0] if "metric" in smk.input.keys() else None
names = ("total", "curves_used")


def blocks(name):
    """(rows, cols, values) of every block, for one matrix."""
    for path in smk.input.blocks:
        with np.load(path) as z:
            total, used = combine_block(z["per_curve"], metric)
            yield z["rows"].tolist(), z["cols"].tolist(), total if name == "total" else used


with step("gather", str(smk.output.store)):
    with create_matrices(smk.output.store, list(names), scans,
                         {"parameters": dict(smk.params.options)}) as arrays:
        for name in names:
            assemble_symmetric_into(arrays[name], partial(blocks, name), ids, subset=True)
print(f"{len(ids)} scans, {smk.wildcards.radial_method}"
      f"{'' if metric is None else ' under ' + str(smk.input.metric)}")
