"""radial_curves: a batch of scans' radial faces from their canonical meshes
(facegeo.workflow.radial.radial_batch); the batch's status table is the job's tracked output."""

import json
from pathlib import Path

import pandas as pd
from _helpers import log_to, write_csv

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.workflow.jobs import STATUS_COLUMNS  # noqa: E402
from facegeo.workflow.radial import radial_batch, radial_options  # noqa: E402

level = float(json.loads(Path(smk.input.max_level).read_text())["max_level"])
statuses = radial_batch(list(smk.params.rows), smk.params.frames_root, smk.params.curves_root,
                        smk.wildcards.rr, options=radial_options(dict(smk.params.radial), level),
                        on_scan_error=smk.params.on_scan_error)
write_csv(smk.output.status, pd.DataFrame(statuses, columns=list(STATUS_COLUMNS)))
