"""Workflow configuration logic that lives in the package (testable without Snakemake):
validation against the config schema, defaults taken from the library's option classes,
and sweep combinations.

Defaults have one source. For the sections backed by an option class (``preprocess``:
`facegeo.preprocess.PreprocessOptions`; ``curves``: `facegeo.pipeline.CurveOptions` and
`facegeo.curves.AUTO_LEVEL_SAFETY`) the schema gives no default: `with_defaults` fills the
missing keys from the class, so the workflow and the library cannot drift apart. The one
workflow-only default there is ``curves.max_level: auto`` (the library's `CurveOptions`
defaults to a fixed `DEFAULT_MAX_LEVEL`; a workflow run picks one `L` for all its scans).
Other sections keep their defaults in the schema.

Sweeps: ``sweep.parameters`` nests like the config with a list of values at each swept key;
`flatten` names them ``section__key``, `sweep_combinations` lists every combination and
checks that each gives a valid config.
"""

from __future__ import annotations

import dataclasses
import itertools
from pathlib import Path
from typing import Any

from facegeo.errors import ConfigError

__all__ = ["SCHEMA", "load_schema", "validate", "library_defaults", "with_defaults", "flatten",
           "nest", "merge", "sweep_combinations"]

#: The workflow's config schema.
SCHEMA = Path(__file__).resolve().parents[1] / "workflow" / "schemas" / "config.schema.yaml"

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
    from facegeo.curves import AUTO_LEVEL_SAFETY
    from facegeo.pipeline import CurveOptions
    from facegeo.preprocess import PreprocessOptions

    pre = {f.name: f.default for f in dataclasses.fields(PreprocessOptions)}
    cur = {f.name: f.default for f in dataclasses.fields(CurveOptions)}
    curves = {key: cur[name] for key, name in _CURVE_KEYS.items()}
    curves["safety"] = float(AUTO_LEVEL_SAFETY)
    curves.update(_WORKFLOW_DEFAULTS["curves"])
    return {"preprocess": pre, "curves": curves}


def with_defaults(config: dict) -> dict:
    """`config` (validated, schema defaults filled) with the class-backed defaults added
    where a key is absent; `config` itself is not changed."""
    out = dict(config)
    for section, defaults in library_defaults().items():
        given = dict(out.get(section) or {})
        for key, value in defaults.items():
            given.setdefault(key, value)
        out[section] = given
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
    try:
        data = _fill_and_check(config, schema)
    except jsonschema.ValidationError as exc:
        raise ConfigError(f"{name}: invalid config at {_where(exc)}: {exc.message}") from None
    return with_defaults(data)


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
