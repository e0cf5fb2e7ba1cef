"""Workflow configuration logic that lives in the package (testable without Snakemake):
validation against the config schema, defaults taken from the library's option classes,
and sweep combinations.

Defaults have one source. For the sections backed by an option class (``preprocess``:
`facegeo.mesh.preprocess.PreprocessOptions`; ``curves``: `facegeo.curves.pipeline.CurveOptions`,
`facegeo.curves.pipeline.DEFAULT_AUTO_COVERAGE` and `facegeo.curves.levels.AUTO_LEVEL_SAFETY`) the
schema gives no default: `with_defaults` fills the missing keys from the library, so the
workflow and the library cannot drift apart. The one
workflow-only default there is ``curves.max_level: auto`` (the library's `CurveOptions`
defaults to a fixed `DEFAULT_MAX_LEVEL`; a workflow run picks one `L` for all its scans).
Other sections keep their defaults in the schema.

Sweeps: ``sweep.parameters`` nests like the config with a list of values at each swept key;
`flatten` names them ``section__key``, `sweep_combinations` lists every combination and
checks that each gives a valid config. `stage_plan` gives each combination the folders its
stages write to: stages a swept key does not touch are shared between combinations (keyed by
a hash of the keys they depend on, `STAGE_KEYS`), so a sweep runs in one Snakemake DAG.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import re
from importlib import resources
from pathlib import Path
from collections.abc import Mapping
from typing import Any

from facegeo.core.errors import ConfigError

__all__ = ["SCHEMA", "load_schema", "validate", "library_defaults", "with_defaults", "flatten",
           "nest", "merge", "sweep_combinations", "STAGE_KEYS", "AUTO_STAGE_SIZES",
           "stage_values", "stage_hash", "Combination", "combination_name", "folder_value",
           "check_finite", "stage_plan", "train_dataset", "dataset_options",
           "range_scanner_defaults", "dataset_scans"]

#: The workflow's config schema (package data; ``workflow/schemas/config.schema.yaml`` links to it).
SCHEMA = Path(str(resources.files(__package__).joinpath("config.schema.yaml")))

#: Config keys whose default is taken from a library class: section -> {config key: field}.
_CURVE_KEYS = {"levels": "n_levels", "points": "n_samples", "distance": "distance",
               "extraction": "extraction"}

#: Workflow-only defaults in the class-backed sections.
_WORKFLOW_DEFAULTS = {"curves": {"max_level": "auto"}}


def load_schema(path: str | Path = SCHEMA) -> dict:
    """The config schema (YAML) as a dict."""
    import yaml

    try:
        with open(path) as fh:
            return yaml.safe_load(fh)
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the config schema: {exc}") from None


def library_defaults() -> dict[str, dict[str, Any]]:
    """Defaults of the class-backed sections, from the classes themselves (JSON types)."""
    from facegeo.curves.levels import AUTO_LEVEL_SAFETY
    from facegeo.curves.pipeline import DEFAULT_AUTO_COVERAGE, CurveOptions
    from facegeo.mesh.preprocess import PreprocessOptions

    pre = {f.name: f.default for f in dataclasses.fields(PreprocessOptions)}
    cur = {f.name: f.default for f in dataclasses.fields(CurveOptions)}
    curves = {key: cur[name] for key, name in _CURVE_KEYS.items()}
    curves["safety"] = float(AUTO_LEVEL_SAFETY)
    curves["auto_coverage"] = float(DEFAULT_AUTO_COVERAGE)
    curves.update(_WORKFLOW_DEFAULTS["curves"])
    return {"preprocess": pre, "curves": curves}


def range_scanner_defaults() -> dict[str, Any]:
    """Defaults of a ``scanner`` section of kind range: the fields of
    `facegeo.data.range_scanner.RangeScannerSettings` (pairs as lists)."""
    from facegeo.data.range_scanner import RangeScannerSettings

    return {f.name: (list(f.default) if isinstance(f.default, tuple) else f.default)
            for f in dataclasses.fields(RangeScannerSettings)}


def _scanner_with_defaults(section: dict | None) -> dict | None:
    if not isinstance(section, dict) or section.get("kind", "mesh") != "range":
        return section
    return {**range_scanner_defaults(), **section}


def with_defaults(config: dict) -> dict:
    """`config` (validated, schema defaults filled) with the class-backed defaults added
    where a key is absent (also in a ``scanner`` section of kind range, of ``dataset`` and
    of ``metric.train``); `config` itself is not changed."""
    out = dict(config)
    for section, defaults in library_defaults().items():
        given = dict(out.get(section) or {})
        for key, value in defaults.items():
            given.setdefault(key, value)
        out[section] = given
    if isinstance(out.get("dataset"), dict) and "scanner" in out["dataset"]:
        out["dataset"] = {**out["dataset"],
                          "scanner": _scanner_with_defaults(out["dataset"]["scanner"])}
    train = (out.get("metric") or {}).get("train") if isinstance(out.get("metric"), dict) \
        else None
    if isinstance(train, dict) and "scanner" in train:
        out["metric"] = {**out["metric"],
                         "train": {**train, "scanner": _scanner_with_defaults(train["scanner"])}}
    return out


def _fill_and_check(config: dict, schema: dict) -> dict:
    """A copy of `config` with the schema defaults filled; raises jsonschema's error."""
    import jsonschema

    validator_cls = jsonschema.Draft202012Validator

    def set_defaults(validator, properties, instance, subschema):
        if isinstance(instance, dict):
            for key, sub in properties.items():
                if isinstance(sub, dict) and "default" in sub:
                    instance.setdefault(key, _copy(sub["default"]))
        yield from validator_cls.VALIDATORS["properties"](validator, properties, instance,
                                                         subschema)

    filling = jsonschema.validators.extend(validator_cls, {"properties": set_defaults})
    data = _copy(config)
    filling(schema).validate(data)
    return data


def _where(exc) -> str:
    return ".".join(str(p) for p in exc.absolute_path) or "(top level)"


def validate(config: dict, schema: dict | None = None, name: str = "config") -> dict:
    """Validate `config` against the schema (JSON Schema 2020-12) and return it with every
    default filled (schema defaults, then `with_defaults`).

    Raises
    ------
    ConfigError
        Naming the key path and the problem.
    """
    import jsonschema

    schema = load_schema() if schema is None else schema
    check_finite(config, name)
    try:
        data = _fill_and_check(config, schema)
    except jsonschema.ValidationError as exc:
        raise ConfigError(f"{name}: invalid config at {_where(exc)}: {exc.message}") from None
    data = with_defaults(data)
    curves, distance = data.get("curves") or {}, data.get("distance") or {}
    if curves.get("partial_levels") and distance.get("mode") == "refine":
        raise ConfigError(f"{name}: invalid config at curves.partial_levels: partial levels "
                          "need distance.mode exact (the lower bounds of refine mode do not "
                          "take partial levels)")
    if curves.get("partial_levels") and curves.get("extraction") != "isoline":
        raise ConfigError(f"{name}: invalid config at curves.partial_levels: partial levels "
                          f"need curves.extraction isoline, not {curves.get('extraction')!r}")
    radial = data.get("radial") or {}
    if (radial.get("enabled") and radial.get("restore") == "pca"
            and (data.get("metric") or {}).get("train") is None):
        raise ConfigError(f"{name}: invalid config at radial.restore: pca restores missing "
                          "curves from a model fitted on training faces and needs metric.train "
                          "(or use mirror)")
    return data


def check_finite(config: Any, name: str = "config", _path: str = "") -> None:
    """Raise `ConfigError` at the first NaN or infinite number in `config` (nested dicts and
    lists): JSON Schema bounds compare false with NaN, so ``.nan`` would pass every
    ``minimum``, and no key of the schema means anything by an infinite value."""
    if isinstance(config, dict):
        for key, value in config.items():
            check_finite(value, name, f"{_path}.{key}" if _path else str(key))
    elif isinstance(config, (list, tuple)):
        for i, value in enumerate(config):
            check_finite(value, name, f"{_path}.{i}" if _path else str(i))
    elif isinstance(config, float) and not math.isfinite(config):
        raise ConfigError(f"{name}: invalid config at {_path or '(top level)'}: {config!r} is "
                          f"not a finite number")


def _copy(value):
    if isinstance(value, dict):
        return {k: _copy(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_copy(v) for v in value]
    return value


# --------------------------------------------------------------------------- sweeps


def flatten(mapping: dict, prefix: str = "") -> dict[str, Any]:
    """Nested dict -> ``{"section__key": value}`` (leaves are non-dict values)."""
    out = {}
    for key, value in mapping.items():
        name = f"{prefix}__{key}" if prefix else str(key)
        if isinstance(value, dict):
            out.update(flatten(value, name))
        else:
            out[name] = value
    return out


def nest(flat: dict[str, Any]) -> dict:
    """Inverse of `flatten`."""
    out: dict = {}
    for name, value in flat.items():
        keys = name.split("__")
        node = out
        for k in keys[:-1]:
            node = node.setdefault(k, {})
        node[keys[-1]] = value
    return out


def merge(base: dict, extra: dict) -> dict:
    """`extra` merged over `base`, recursively for dicts (neither is changed)."""
    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in base.items()}
    for k, v in extra.items():
        out[k] = merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def sweep_combinations(config: dict, schema: dict | None = None) -> list[dict[str, Any]]:
    """Every combination of ``config["sweep"]["parameters"]``, as flat ``section__key`` rows
    in `itertools.product` order of the sorted names; each combination merged over the config
    without its sweep must be a valid config.

    Raises
    ------
    ConfigError
        A swept key without a non-empty list of values, or a combination giving an invalid
        config (naming the combination and the key).
    """
    check_finite(config)
    flat = flatten(config["sweep"]["parameters"])
    for name, values in flat.items():
        if not isinstance(values, list) or not values:
            raise ConfigError(f"config sweep.parameters.{name.replace('__', '.')}: "
                              f"expected a non-empty list of values")
    names = sorted(flat)
    rows = [dict(zip(names, combo)) for combo in itertools.product(*(flat[n] for n in names))]
    base = {k: v for k, v in config.items() if k != "sweep"}
    schema = load_schema() if schema is None else schema
    import jsonschema

    for row in rows:  # every combination must be a valid config, before anything runs
        try:
            _fill_and_check(merge(base, nest(row)), schema)
        except jsonschema.ValidationError as exc:
            raise ConfigError(f"config sweep: combination {row} gives an invalid config at "
                              f"{_where(exc)}: {exc.message}") from None
    return rows


# --------------------------------------------------------------------------- stages

#: Config keys each shared stage depends on (section, key); key None = the whole section.
#: The frames stage (data, pre-processing, nose tip, frame, surface distance) and the ICP
#: blocks read the scans; the curves stage adds every ``curves`` key; everything after the
#: curves (distances, fitted metric, means, recognition, figures) is per combination.
STAGE_KEYS = {
    "frames": (("dataset", None), ("preprocess", None), ("on_scan_error", None),
               ("scans_per_job", None), ("curves", "distance"), ("curves", "safety")),
}
STAGE_KEYS["curves"] = STAGE_KEYS["frames"] + (("curves", None),)
STAGE_KEYS["icp"] = STAGE_KEYS["frames"] + (("baseline", None),)

#: The job-size keys a shared stage depends on (`facegeo.workflow.sizes.SIZE_KEYS`) and the
#: fixed size `stage_values` records for their value ``auto``: a job size changes no result,
#: only how the work is split, so a stage's folder is named alike whether its jobs are sized
#: ``auto`` or by these numbers.
AUTO_STAGE_SIZES = {("scans_per_job",): 8, ("baseline", "block_size"): 20,
                    ("baseline", "registered", "scans_per_job"): 50}

#: Keys added to a stage's sections after stage folders were first named, with the value that
#: does what every run did before the key existed: at that value `stage_values` leaves the key
#: out, so an existing config names the folders it named before. (``min_edge_length``: inputs
#: coarser than 2 mm, every data set facegeo generates with the mesh scanner, are
#: pre-processed byte for byte as before.)
LATER_KEYS = {"curves": {"partial_levels": False}, "preprocess": {"min_edge_length": 2.0},
              "baseline": {"crop_radius": None, "trim": 0.0}}

#: Keys of the ``baseline`` section that only the registered mode reads.
REGISTERED_KEYS = ("mode", "registered")


def baseline_options(config: dict) -> dict:
    """The ``baseline`` section as the chosen mode reads it: in mode ``pairwise`` without
    `REGISTERED_KEYS` (so a pairwise run records, and a sweep's ICP folder depends on,
    exactly the pairwise keys), in mode ``registered`` the whole section."""
    section = _copy(config.get("baseline") or {})
    if section.get("mode", "pairwise") == "pairwise":
        return {k: v for k, v in section.items() if k not in REGISTERED_KEYS}
    return section

#: Where the stages of a plain run (no sweep) write: the one layout of the README.
PLAIN_ROOT = "results"
#: Where a sweep's shared stages write: ``<SWEEP_STAGES>/<stage>-<hash>``.
SWEEP_STAGES = "results/sweep/stages"
#: Keys a sweep may not change (they choose which rules exist).
UNSWEPT = ("dataset__kind", "metric__train")


def dataset_options(section: dict) -> dict:
    """A data-set section as the stages read it: without ``scanner`` when that is of kind
    mesh (the scanner every data set had before kinds existed), so that ``scanner: {kind:
    mesh}`` and no scanner give the same stage folders."""
    out = _copy(section)
    scanner = out.get("scanner")
    if isinstance(scanner, dict) and scanner.get("kind", "mesh") == "mesh":
        del out["scanner"]
    return out


def stage_values(config: dict, stage: str) -> dict:
    """The config values the stage depends on (`STAGE_KEYS`), nested like the config; of
    ``baseline``, the keys its mode reads (`baseline_options`); of ``dataset``, what
    `dataset_options` keeps; a job size ``auto`` as the number `AUTO_STAGE_SIZES` gives it."""
    out: dict = {}
    for section, key in STAGE_KEYS[stage]:
        if section not in config:
            continue
        if section == "baseline" and key is None:
            out[section] = {k: v for k, v in baseline_options(config).items()
                            if not (k in LATER_KEYS[section] and v == LATER_KEYS[section][k])}
        elif section == "dataset" and key is None and isinstance(config[section], dict):
            out[section] = dataset_options(config[section])
        elif section in LATER_KEYS and key is None and isinstance(config[section], dict):
            out[section] = {k: _copy(v) for k, v in config[section].items()
                            if not (k in LATER_KEYS[section] and v == LATER_KEYS[section][k])}
        elif key is None:
            out[section] = _copy(config[section])
        elif isinstance(config[section], dict) and key in config[section]:
            out.setdefault(section, {})[key] = _copy(config[section][key])
    for keys, size in AUTO_STAGE_SIZES.items():
        node = out
        for key in keys[:-1]:
            node = node.get(key) if isinstance(node, dict) else None
        if isinstance(node, dict) and node.get(keys[-1]) == "auto":
            node[keys[-1]] = size
    return out


def stage_hash(config: dict, stage: str) -> str:
    """A 12-hex-digit digest of `stage_values` (canonical JSON: sorted keys, no spaces)."""
    text = json.dumps(stage_values(config, stage), sort_keys=True, separators=(",", ":"),
                      default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


@dataclasses.dataclass(frozen=True)
class Combination:
    """One configuration a run computes, and the folders its stages write to.

    Attributes
    ----------
    values : dict
        The swept values (flat ``section__key`` names); empty for a plain run.
    config : dict
        The full config (validated, defaults filled) of this combination.
    roots : dict
        ``frames``, ``curves``, ``icp``: the shared stages' folders; ``run``: this
        combination's own folder (distances, means, recognition, figures, report). All
        ``results`` in a plain run.
    """

    values: dict
    config: dict
    roots: dict


#: A swept value is shown as it is in its folder name when it matches this (letters, digits,
#: ``. _ + -``, not starting with a punctuation mark, not ending with a dot, at most 64
#: characters): then it can be neither a path separator, ``..``, a hidden name nor a name that
#: Windows or macOS would alter. Any other value is written as `folder_value` says.
SAFE_VALUE = re.compile(r"[A-Za-z0-9](?:[A-Za-z0-9._+-]{0,62}[A-Za-z0-9_+-])?")


def _value_digest(value: Any) -> str:
    text = json.dumps(value, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode("utf-8", "surrogatepass")).hexdigest()[:12]


def folder_value(value: Any, hashed: bool = False) -> str:
    """The part of a sweep folder name that stands for one swept value.

    ``str(value)`` when it matches `SAFE_VALUE` (and `hashed` is False); otherwise ``_``, up
    to 24 characters of the value with every character outside ``A-Za-z0-9._+-`` replaced by
    ``_``, ``-`` and 12 hex digits of the SHA-256 of the value's JSON. A value of the second
    kind starts with ``_`` and one of the first kind cannot, so the two never meet; the digest
    tells apart values that differ only in the characters replaced (or only in case, on a
    file system that ignores case: `combination_name` hashes those). The readable value stays
    in the sweep's table.

    Parameters
    ----------
    value : JSON value
    hashed : bool
        Use the second form even for a safe value.
    """
    text = str(value)
    if not hashed and SAFE_VALUE.fullmatch(text):
        return text
    slug = re.sub(r"[^A-Za-z0-9._+-]+", "_", text)[:24].strip("._-")
    return f"_{slug}-{_value_digest(value)}"


def combination_name(values: dict, siblings: list[dict] | None = None) -> str:
    """``section__key~value/...`` in sorted key order (the sweep's folder below
    results/sweep), each value written by `folder_value`: never a path separator, ``..``, a
    NUL or any character a file system could refuse or change.

    Parameters
    ----------
    values : dict
        One combination (flat ``section__key`` names).
    siblings : list of dict, optional
        Every combination of the sweep: a value that differs from another value of the same
        key only in letter case gets the hashed form, so that the folders stay distinct on
        file systems that ignore case (macOS, Windows, SMB shares).
    """
    clash: set[tuple[str, str]] = set()
    for key in values:
        seen: dict[str, set[str]] = {}
        for row in siblings or [values]:
            if key in row:
                text = str(row[key])
                seen.setdefault(text.lower(), set()).add(text)
        clash.update((key, t) for group in seen.values() if len(group) > 1 for t in group)
    return "/".join(f"{k}~{folder_value(values[k], (k, str(values[k])) in clash)}"
                    for k in sorted(values))


def stage_plan(config: dict, schema: dict | None = None) -> list[Combination]:
    """Every combination of the run with its stage folders.

    A plain run is one combination whose stages all write to ``results/``. A sweep
    (``config["sweep"]``) is one combination per `sweep_combinations` row; the stages a
    swept key does not touch are shared: each shared stage writes to
    ``results/sweep/stages/<stage>-<stage_hash>``, so combinations that agree on the stage's
    keys (`STAGE_KEYS`) name the same folder and Snakemake computes it once; each
    combination's own outputs go to ``results/sweep/<combination_name>``, a name made only
    of safe characters whatever the swept values hold (`folder_value`).

    Raises
    ------
    ConfigError
        A NaN or infinite number anywhere in the config, a swept key in `UNSWEPT`, and
        whatever `sweep_combinations` raises.
    """
    check_finite(config)
    if "sweep" not in config:
        roots = dict.fromkeys(("frames", "curves", "icp", "run"), PLAIN_ROOT)
        return [Combination({}, config, roots)]
    schema = load_schema() if schema is None else schema
    for name in flatten(config["sweep"]["parameters"]):
        if any(name == u or name.startswith(u + "__") for u in UNSWEPT):
            raise ConfigError(f"config sweep.parameters.{name.replace('__', '.')}: this key "
                              f"cannot be swept (it chooses which steps run); make one run "
                              f"per value instead")
    rows = sweep_combinations(config, schema)
    base = {k: v for k, v in config.items() if k != "sweep"}
    plan = []
    for row in rows:
        full = with_defaults(_fill_and_check(merge(base, nest(row)), schema))
        roots = {stage: f"{SWEEP_STAGES}/{stage}-{stage_hash(full, stage)}"
                 for stage in ("frames", "curves", "icp")}
        roots["run"] = f"results/sweep/{combination_name(row, rows)}"
        plan.append(Combination(dict(row), full, roots))
    return plan


def train_dataset(config: dict, schema: dict | None = None) -> dict | None:
    """``metric.train`` with the ``dataset`` defaults filled in (None when there is no fit).

    Raises
    ------
    ConfigError
        A morphable training set without ``model``, a folder one without ``manifest``, or a
        training set that would hold the evaluated identities (same kind and seed, or the
        same manifest).
    """
    train = (config.get("metric") or {}).get("train")
    if train is None:
        return None
    schema = load_schema() if schema is None else schema
    props = schema["properties"]["dataset"]["properties"]
    out = {k: _copy(v["default"]) for k, v in props.items() if "default" in v}
    out.update(train)
    for key, kind in (("model", "morphable"), ("manifest", "folder")):
        if out["kind"] == kind and key not in out:
            raise ConfigError(f"config metric.train: kind {kind} needs {key}")
    dataset = config["dataset"]
    same = out["kind"] == dataset["kind"] and (
        out.get("manifest") == dataset.get("manifest") if out["kind"] == "folder" else
        out["seed"] == dataset["seed"] and out.get("model") == dataset.get("model"))
    if same:
        raise ConfigError("config metric.train: the training data set would hold the evaluated "
                          "identities (same kind and seed, or the same manifest); fit on other "
                          "identities (e.g. another seed)")
    return out


def dataset_scans(dataset: Mapping | None) -> int | None:
    """The number of scans a data-set section (``dataset`` or ``metric.train``, defaults
    filled in) holds, as known before it is read: subjects x expressions of a generated one,
    the rows of a folder's manifest; None when the manifest cannot be read (the data rule
    then reports why).
    """
    if not dataset:
        return None
    if dataset["kind"] in ("synthetic", "morphable"):
        return int(dataset["subjects"]) * len(dataset["expressions"])
    from facegeo.core.errors import FacegeoError
    from facegeo.data.manifest import read_manifest

    try:
        return len(read_manifest(dataset["manifest"], check_files=False))
    except (FacegeoError, OSError, ValueError):
        return None
