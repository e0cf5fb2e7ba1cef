"""facegeo.workflow.config: schema validation, one source for defaults, sweep combinations."""

import dataclasses
from pathlib import Path

import jsonschema
import pytest
import yaml

from facegeo.workflow import config as fc
from facegeo.curves.levels import AUTO_LEVEL_SAFETY
from facegeo.core.errors import ConfigError
from facegeo.curves.pipeline import DEFAULT_AUTO_COVERAGE, CurveOptions
from facegeo.mesh.preprocess import PreprocessOptions

REPO = Path(__file__).resolve().parents[1]


def _load(name):
    return yaml.safe_load((REPO / "config" / name).read_text())


def test_schema_is_2020_12_so_snakemake_has_a_validator():
    schema = fc.load_schema()
    assert schema["$schema"] == jsonschema.Draft202012Validator.META_SCHEMA["$schema"]


def test_defaults_come_from_the_library_classes_only():
    schema = fc.load_schema()
    pre = schema["properties"]["preprocess"]["properties"]
    fields = {f.name for f in dataclasses.fields(PreprocessOptions)}
    assert set(pre) == fields
    assert not any("default" in sub for sub in pre.values())
    cur = schema["properties"]["curves"]["properties"]
    backed = ("levels", "points", "distance", "extraction", "safety", "max_level",
              "auto_coverage")
    assert not any("default" in cur[k] for k in backed)
    full = fc.validate({})
    assert full["preprocess"] == dataclasses.asdict(PreprocessOptions())
    c = CurveOptions()
    assert {k: full["curves"][k] for k in backed} == {
        "levels": c.n_levels, "points": c.n_samples, "distance": c.distance,
        "extraction": c.extraction, "safety": AUTO_LEVEL_SAFETY, "max_level": "auto",
        "auto_coverage": DEFAULT_AUTO_COVERAGE}
    # the filled config is itself valid, and what a config gives wins
    jsonschema.Draft202012Validator(schema).validate(full)
    given = fc.validate({"preprocess": {"remesh_iterations": 2}, "curves": {"levels": 7}})
    assert given["preprocess"]["remesh_iterations"] == 2
    assert given["preprocess"]["smooth_iterations"] == PreprocessOptions().smooth_iterations
    assert given["curves"]["levels"] == 7 and given["curves"]["points"] == c.n_samples
    # schema defaults still fill the other sections
    assert full["dataset"]["kind"] == "synthetic"


def test_shipped_configs_validate():
    base = _load("config.yaml")
    names = sorted(p.name for p in (REPO / "config").glob("*.yaml"))
    assert {"config.yaml", "smoke.yaml", "morphable.yaml", "morphable60.yaml",
            "sweep.yaml"} <= set(names)
    for name in names:
        cfg = fc.merge(base, _load(name))
        fc.validate(cfg, name=name)


def test_bad_config_names_the_key():
    with pytest.raises(ConfigError, match=r"invalid config at curves\.levels: 0 is less"):
        fc.validate({"curves": {"levels": 0}})
    with pytest.raises(ConfigError, match="preprocess"):
        fc.validate({"preprocess": {"remesh_iteration": 3}})


def test_flatten_nest_merge():
    d = {"a": {"b": 1, "c": {"d": [1, 2]}}, "e": 3}
    assert fc.flatten(d) == {"a__b": 1, "a__c__d": [1, 2], "e": 3}
    assert fc.nest(fc.flatten(d)) == d
    m = fc.merge(d, {"a": {"c": {"d": 5}}, "f": 1})
    assert m == {"a": {"b": 1, "c": {"d": 5}}, "e": 3, "f": 1}
    assert d["a"]["c"]["d"] == [1, 2]                  # inputs unchanged


def test_sweep_combinations():
    cfg = fc.validate(fc.merge(_load("config.yaml"), _load("sweep.yaml")))
    rows = fc.sweep_combinations(cfg)
    assert len(rows) == 3 * 2 * 2
    assert list(rows[0]) == sorted(rows[0])
    assert len({tuple(sorted(r.items())) for r in rows}) == 12
    assert {r["curves__levels"] for r in rows} == {5, 10, 20}
    bad = fc.merge(cfg, {"sweep": {"parameters": {"curves": {"levels": [5, 0]}}}})
    with pytest.raises(ConfigError, match=r"invalid config at curves\.levels: 0 is less than"):
        fc.sweep_combinations(bad)
    bad = fc.merge(cfg, {"sweep": {"parameters": {"curves": {"levels": 5}}}})
    with pytest.raises(ConfigError, match="non-empty list"):
        fc.sweep_combinations(bad)


def test_stage_plan_of_a_plain_run_is_the_one_results_layout():
    cfg = fc.validate(_load("config.yaml"))
    (only,) = fc.stage_plan(cfg)
    assert only.values == {} and set(only.roots.values()) == {"results"}


def test_stage_plan_shares_what_a_swept_key_does_not_touch():
    cfg = fc.validate(fc.merge(_load("config.yaml"), _load("sweep.yaml")))
    plan = fc.stage_plan(cfg)
    assert len(plan) == 12
    roots = {stage: {c.roots[stage] for c in plan} for stage in ("frames", "curves", "icp", "run")}
    # curves.levels x curves.points x distance.weights.velocity: one frames stage and one set
    # of ICP blocks, a curves stage per (levels, points), a folder per combination
    assert [len(roots[s]) for s in ("frames", "icp", "curves", "run")] == [1, 1, 6, 12]
    first = plan[0]
    assert first.roots["run"] == ("results/sweep/curves__levels~5/curves__points~50/"
                                  "distance__weights__velocity~1.0")
    assert first.config["curves"]["levels"] == 5
    assert first.config["distance"]["weights"]["velocity"] == 1.0
    for c in plan:  # combinations that agree on a stage's keys share its folder, only they
        for d in plan:
            same_curves = (c.config["curves"] == d.config["curves"])
            assert (c.roots["curves"] == d.roots["curves"]) == same_curves
    # a swept pre-processing key splits the frames (and so everything after them)
    pre = fc.merge(cfg, {"sweep": {"parameters": {"preprocess": {"remesh_iterations": [2, 3]}}}})
    plan = fc.stage_plan(fc.validate(pre))
    assert len({c.roots["frames"] for c in plan}) == 2
    assert len({c.roots["icp"] for c in plan}) == 2


def test_stage_hash_depends_on_the_stage_keys_only():
    cfg = fc.validate(_load("config.yaml"))
    other = fc.merge(cfg, {"distance": {"weights": {"velocity": 3.0}}, "figures": {"path_steps": 7}})
    for stage in ("frames", "curves", "icp"):
        assert fc.stage_hash(cfg, stage) == fc.stage_hash(other, stage)
    levels = fc.merge(cfg, {"curves": {"levels": 7}})
    assert fc.stage_hash(cfg, "frames") == fc.stage_hash(levels, "frames")
    assert fc.stage_hash(cfg, "curves") != fc.stage_hash(levels, "curves")
    safety = fc.merge(cfg, {"curves": {"safety": 0.9}})
    assert fc.stage_hash(cfg, "frames") != fc.stage_hash(safety, "frames")
    icp = fc.merge(cfg, {"baseline": {"max_points": 123}})
    assert fc.stage_hash(cfg, "icp") != fc.stage_hash(icp, "icp")
    assert fc.stage_hash(cfg, "curves") == fc.stage_hash(icp, "curves")



def test_partial_levels_key_hash_and_what_it_cannot_go_with():
    cfg = fc.validate(_load("config.yaml"))
    assert "partial_levels" not in cfg["curves"]          # absent: off, as before the key
    off = fc.validate(fc.merge(cfg, {"curves": {"partial_levels": False}}))
    on = fc.validate(fc.merge(cfg, {"curves": {"partial_levels": True}}))
    assert fc.stage_hash(off, "curves") == fc.stage_hash(cfg, "curves")
    assert fc.stage_hash(on, "curves") != fc.stage_hash(cfg, "curves")
    assert fc.stage_hash(on, "frames") == fc.stage_hash(cfg, "frames")
    with pytest.raises(ConfigError, match=r"curves\.partial_levels: .*distance\.mode exact"):
        fc.validate(fc.merge(on, {"distance": {"mode": "refine"}}))
    with pytest.raises(ConfigError, match=r"curves\.partial_levels: .*isoline, not 'strip'"):
        fc.validate(fc.merge(on, {"curves": {"extraction": "strip"}}))
    with pytest.raises(ConfigError, match="partial_levels"):
        fc.validate(fc.merge(cfg, {"curves": {"partial_levels": "yes"}}))

def test_pca_restoration_of_radial_curves_needs_a_training_set():
    cfg = fc.validate(_load("config.yaml"))
    assert cfg["radial"]["restore"] is None
    on = {"radial": {"enabled": True, "restore": "pca"}}
    if cfg["metric"].get("train") is None:
        cfg = fc.merge(cfg, {"metric": {"train": {"seed": cfg["dataset"]["seed"] + 1}}})
    assert fc.validate(fc.merge(cfg, on))["radial"]["restore"] == "pca"
    with pytest.raises(ConfigError, match=r"radial\.restore: pca .*needs metric\.train"):
        fc.validate(fc.merge(cfg, {**on, "metric": {"train": None}}))
    # off, the key is not checked; an unknown method is refused by the schema
    fc.validate(fc.merge(cfg, {"radial": {"restore": "pca"}, "metric": {"train": None}}))
    with pytest.raises(ConfigError, match=r"radial\.restore"):
        fc.validate(fc.merge(cfg, {"radial": {"restore": "median"}}))


def test_baseline_options_are_those_of_the_mode():
    cfg = fc.validate(_load("config.yaml"))
    section = cfg["baseline"]
    assert section["mode"] == "pairwise" and section["registered"]["reference"] is None
    pairwise = fc.baseline_options(cfg)
    assert pairwise == {k: v for k, v in section.items() if k not in ("mode", "registered")}
    assert "init" in pairwise and "block_size" in pairwise
    # a pairwise run's ICP folder (and records) do not depend on the registered mode's keys
    unused = fc.validate(fc.merge(cfg, {"baseline": {"registered": {"radius": 70.0}}}))
    assert fc.stage_hash(unused, "icp") == fc.stage_hash(cfg, "icp")
    registered = fc.validate(fc.merge(cfg, {"baseline": {"mode": "registered"}}))
    assert fc.baseline_options(registered) == registered["baseline"]
    assert fc.stage_hash(registered, "icp") != fc.stage_hash(cfg, "icp")
    radius = fc.validate(fc.merge(registered, {"baseline": {"registered": {"radius": 70.0}}}))
    assert fc.stage_hash(radius, "icp") != fc.stage_hash(registered, "icp")
    with pytest.raises(ConfigError, match="min_coverage"):
        fc.validate(fc.merge(cfg, {"baseline": {"registered": {"min_coverage": 0.5}}}))


def test_keys_that_choose_the_rules_cannot_be_swept():
    cfg = fc.validate(_load("config.yaml"))
    bad = fc.merge(cfg, {"sweep": {"parameters": {"dataset": {"kind": ["synthetic", "morphable"]}}}})
    with pytest.raises(ConfigError, match="dataset.kind: this key cannot be swept"):
        fc.stage_plan(bad)


def test_train_dataset_fills_defaults_and_refuses_the_evaluated_identities():
    cfg = fc.validate(_load("config.yaml"))
    train = fc.train_dataset(cfg)
    assert train["seed"] == 100 and train["units"] == "mm" and train["kind"] == "synthetic"
    assert fc.train_dataset(fc.merge(cfg, {"metric": {"train": None}})) is None
    same = fc.merge(cfg, {"metric": {"train": {"seed": cfg["dataset"]["seed"]}}})
    with pytest.raises(ConfigError, match="would hold the evaluated identities"):
        fc.train_dataset(same)
    with pytest.raises(ConfigError, match="kind folder needs manifest"):
        fc.train_dataset(fc.merge(cfg, {"metric": {"train": {"kind": "folder"}}}))


HOSTILE_VALUES = ["../../../../../../outside/x", "/etc", "..", ".", "a/b", "x\0y", "", " ",
                  "C:\\temp", "con", "~", ".hidden", "-rf", "a" * 90, "Neutral", "neutral",
                  "10.", "ok-value_1.5"]


def test_swept_values_become_safe_unique_folder_names():
    cfg = fc.validate(_load("config.yaml"))
    sweep = {"sweep": {"parameters": {"recognition": {"gallery_expression": HOSTILE_VALUES}}}}
    plan = fc.stage_plan(fc.merge(cfg, sweep))
    assert len(plan) == len(HOSTILE_VALUES)
    names = []
    for c in plan:
        root = c.roots["run"]
        assert root.startswith("results/sweep/recognition__gallery_expression~")
        part = root[len("results/sweep/"):]
        assert "/" not in part and "\\" not in part and "\0" not in part and ".." not in part
        assert len(part.encode()) <= 255 and not part.endswith((".", " "))
        assert fc.SAFE_VALUE.fullmatch(part.split("~", 1)[1].lstrip("_")) or \
            part.split("~", 1)[1].startswith("_")
        names.append(part)
        # the readable value stays with the combination (the sweep's table is made from it)
        assert c.values["recognition__gallery_expression"] in HOSTILE_VALUES
    # unique, also on a file system that ignores case
    assert len({n.lower() for n in names}) == len(names)
    by_value = dict(zip((c.values["recognition__gallery_expression"] for c in plan), names))
    assert by_value["ok-value_1.5"] == "recognition__gallery_expression~ok-value_1.5"
    # values that differ only in case are both hashed; the others keep their readable name
    assert by_value["neutral"].split("~")[1].startswith("_neutral-")
    assert by_value["Neutral"].split("~")[1].startswith("_Neutral-")


def test_folder_value_keeps_safe_values_and_hashes_the_others():
    assert fc.folder_value(10.0) == "10.0" and fc.folder_value(1e-05) == "1e-05"
    assert fc.folder_value(True) == "True" and fc.folder_value("neutral") == "neutral"
    hashed = fc.folder_value("../x")
    assert hashed.startswith("_x-") and len(hashed) == len("_x-") + 12
    assert fc.folder_value("../x") == hashed  # deterministic
    assert fc.folder_value("..?x") != hashed  # the characters replaced still count
    assert fc.folder_value([10.0, 5.0]).startswith("_10.0_5.0-")
    assert fc.folder_value("1") != fc.folder_value(1, hashed=True)  # the type counts


@pytest.mark.parametrize("key,value", [
    ("recognition.far_target", float("nan")), ("recognition.far_target", float("inf")),
    ("distance.weights.start", float("nan")), ("distance.weights.velocity", float("inf")),
    ("karcher.tol", float("nan")), ("curves.auto_coverage", float("nan")),
    ("baseline.thresholds", [10.0, float("nan")]), ("preprocess.target_edge_length", float("inf")),
])
def test_nan_and_inf_are_refused_before_anything_runs(key, value):
    cfg = fc.validate(_load("config.yaml"))
    *sections, last = key.split(".")
    bad = fc.merge(cfg, {})
    node = bad
    for s in sections:
        node[s] = dict(node[s])
        node = node[s]
    node[last] = value
    with pytest.raises(ConfigError, match=key.replace(".", r"\.") + r".*not a finite number"):
        fc.validate(bad)
    with pytest.raises(ConfigError, match="not a finite number"):
        fc.stage_plan(bad)  # the workflow's path: Snakemake validated it, then the plan
    swept = fc.merge(cfg, {"sweep": {"parameters": fc.nest({key.replace(".", "__"): [value]})}})
    with pytest.raises(ConfigError, match="not a finite number"):
        fc.stage_plan(swept)


def test_yaml_nan_is_refused(tmp_path):
    cfg = yaml.safe_load("recognition: {far_target: .nan}\ncurves: {max_level: .inf}\n")
    with pytest.raises(ConfigError, match=r"far_target: nan is not a finite number"):
        fc.validate(cfg)


def test_every_count_in_the_schema_has_an_upper_bound():
    def walk(node, path):
        if isinstance(node, dict):
            types = node.get("type")
            types = types if isinstance(types, list) else [types]
            if "integer" in types:
                assert "maximum" in node, f"{path}: an integer without a maximum"
            for k, v in node.items():
                yield from walk(v, f"{path}/{k}")
        elif isinstance(node, list):
            for i, v in enumerate(node):
                yield from walk(v, f"{path}[{i}]")
        yield None

    list(walk(fc.load_schema(), ""))
    for key in ("levels", "points"):
        with pytest.raises(ConfigError, match=f"curves.{key}"):
            fc.validate({"curves": {key: 10 ** 9}})


def test_later_keys_at_their_library_defaults_name_the_old_folders():
    from facegeo.curves.pipeline import CurveOptions
    from facegeo.eval.icp import BaselineParams
    from facegeo.mesh.preprocess import PreprocessOptions

    assert fc.LATER_KEYS == {"curves": {"partial_levels": CurveOptions().partial_levels},
                             "preprocess": {"min_edge_length":
                                            PreprocessOptions().min_edge_length},
                             "baseline": {"crop_radius": BaselineParams().crop_radius,
                                          "trim": BaselineParams().trim}}
    cfg = fc.validate(_load("config.yaml"))
    assert cfg["preprocess"]["min_edge_length"] == 2.0
    floor = fc.validate(fc.merge(cfg, {"preprocess": {"min_edge_length": 1.0}}))
    assert fc.stage_hash(floor, "frames") != fc.stage_hash(cfg, "frames")
    assert "min_edge_length" not in fc.stage_values(cfg, "frames")["preprocess"]
    # the baseline's crop and trim: left out at their defaults, in the hash when set
    assert not {"crop_radius", "trim"} & set(fc.stage_values(cfg, "icp")["baseline"])
    cropped = fc.validate(fc.merge(cfg, {"baseline": {"crop_radius": 70.0, "trim": 0.2}}))
    assert fc.stage_hash(cropped, "icp") != fc.stage_hash(cfg, "icp")
    assert fc.stage_values(cropped, "icp")["baseline"]["trim"] == 0.2
