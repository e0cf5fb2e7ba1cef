"""max_level: one largest level L for every scan, chosen from the scans that reach it.

A number is used as it is; scans whose curves break below it keep the levels they have (the
rest are missing, `Face.valid`). "auto" is the percentile rule of `facegeo.pipeline.choose_max_level`.
Rejected scans (markers) take no part."""

import json
from pathlib import Path

from _helpers import log_to, write_json

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.pipeline import choose_max_level  # noqa: E402
from facegeo.rejection import read_rejection  # noqa: E402

per_scan = {}
for path in smk.params.summaries:
    if read_rejection(path) is not None:
        continue
    s = json.loads(Path(path).read_text())
    per_scan[s["scan_id"]] = s["largest_valid_level"]
choice = choose_max_level(per_scan, smk.params.max_level, float(smk.params.coverage))
write_json(smk.output.json, choice)
print(f"L = {choice['max_level']} mm: {choice['n_reaching']} of {choice['n_scans']} scans reach it"
      f" ({choice['rule']})")
