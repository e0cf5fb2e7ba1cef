"""max_level: one largest level L for every scan (configured, or the smallest valid one)."""

import json
from pathlib import Path

from _helpers import log_to, write_json

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

per_scan = {}
for path in smk.input.summaries:
    s = json.loads(Path(path).read_text())
    per_scan[s["scan_id"]] = s["largest_valid_level"]
limiting = min(per_scan, key=per_scan.get)
requested = smk.params.max_level
if requested == "auto":
    level = per_scan[limiting]
else:
    level = float(requested)
    too_far = sorted((v, k) for k, v in per_scan.items() if v < level)
    if too_far:
        names = ", ".join(f"{k} ({v:.1f} mm)" for v, k in too_far[:5])
        raise SystemExit(
            f"curves.max_level = {level} mm is beyond the closed level curves of "
            f"{len(too_far)} scan(s): {names}; use at most {per_scan[limiting]:.1f} mm "
            f"or max_level: auto")
write_json(smk.output.json, {"max_level": level, "auto": requested == "auto",
                             "limiting_scan": limiting, "per_scan": per_scan})
print(f"L = {level:.3f} mm (smallest valid level: {limiting}, {per_scan[limiting]:.3f} mm)")
