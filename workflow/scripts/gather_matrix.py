"""gather: blocks of a distance matrix -> one Zarr matrix store and, where the run writes it
(config pairs_csv), a CSV of all pairs.

Each matrix (the total and each part) is written into the store a band of rows at a time
(facegeo.eval.recognition.assemble_symmetric_into), reading one block file's one matrix at a
time: no matrix is whole in memory unless the pairs CSV is written (up to 2,000 scans)."""

from functools import partial

import numpy as np
from _helpers import log_to, read_table, step

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.eval.recognition import assemble_symmetric_into, pairs_tables  # noqa: E402
from facegeo.io.store import create_matrices, read_matrices  # noqa: E402
from facegeo.io.tables import write_table_pieces  # noqa: E402

scans = read_table(smk.input.scans, all_text=True)
ids = scans["scan_id"].tolist()
with np.load(smk.input.blocks[0]) as z:
    names = [k for k in z.files if k not in ("rows", "cols")]


def blocks(name):
    """(rows, cols, values) of every block file, for one matrix."""
    for path in smk.input.blocks:
        with np.load(path) as z:
            yield z["rows"].tolist(), z["cols"].tolist(), z[name]


with step("gather", str(smk.output.store)):
    # blocks may cover more scans than were accepted (ICP blocks cover every scan)
    with create_matrices(smk.output.store, names, scans,
                         {"parameters": dict(smk.params.options)}) as arrays:
        for name in names:
            assemble_symmetric_into(arrays[name], partial(blocks, name), ids, subset=True)
    if "csv" in smk.output.keys():  # every pair, a million at a time
        stored, _, _ = read_matrices(smk.output.store)
        matrices = {name: stored[name] for name in names}  # the columns in the blocks' order
        write_table_pieces(smk.output.csv, pairs_tables(matrices, scans))
print(f"{len(ids)} scans, matrices {names}")
