"""gather: blocks of a distance matrix -> one Zarr matrix store and, where the run writes it
(config pairs_csv), a CSV of all pairs."""

import numpy as np
from _helpers import log_to, read_table, step

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.eval.recognition import assemble_symmetric, pairs_tables  # noqa: E402
from facegeo.io.store import write_matrices  # noqa: E402
from facegeo.io.tables import write_table_pieces  # noqa: E402

scans = read_table(smk.input.scans, all_text=True)
ids = scans["scan_id"].tolist()
names = None
blocks = {}
for path in smk.input.blocks:
    with np.load(path) as z:
        keys = [k for k in z.files if k not in ("rows", "cols")]
        names = names or keys
        for k in keys:
            blocks.setdefault(k, []).append((z["rows"].tolist(), z["cols"].tolist(), z[k]))
with step("gather", str(smk.output.store)):
    # blocks may cover more scans than were accepted (ICP blocks cover every scan)
    matrices = {}
    for k in names:  # each matrix's blocks freed once it is assembled
        matrices[k] = assemble_symmetric(blocks.pop(k), ids, subset=True)
    write_matrices(smk.output.store, matrices, scans, {"parameters": dict(smk.params.options)})
    if "csv" in smk.output.keys():  # every pair, a million at a time
        write_table_pieces(smk.output.csv, pairs_tables(matrices, scans))
print(f"{len(ids)} scans, matrices {names}")
