"""Config validation: typos and wrong types fail at start, naming the key path."""

import copy

import pytest
import yaml

from tests.conftest import REPO
from xdmap.config import ConfigError, load_config, validate_config


def _raw(name="ci"):
    return yaml.safe_load((REPO / "config" / f"{name}.yaml").read_text())


@pytest.mark.parametrize("name", ["config", "ci", "paper", "memory", "kitti360"])
def test_shipped_configs_are_valid(name):
    cfg = load_config(REPO / "config" / f"{name}.yaml")
    assert cfg["profile"] == name if name != "config" else cfg["profile"] == "default"


def test_defaults_are_filled_in():
    cfg = validate_config(_raw())
    assert cfg["sensors"]["gnss"]["sigma_xy_m"] == 0.3
    assert cfg["cities"]["tiny"]["road"]["lane_width_m"] == 3.5
    assert cfg["mapping"]["facing"]["post_offset_m"] == 0.03 and cfg["evaluation"]["reprojection_min_pixels"] == 10


def test_typed_parameters_default_to_the_schema_defaults():
    """A library default that drifts from the schema's would make a test (built on the dataclass)
    and the workflow (built on the config) run different settings."""
    import dataclasses

    from xdmap.detect.simulated import ErrorModel
    from xdmap.mapping.associate import AssociationParams
    from xdmap.mapping.facing import FacingParams
    from xdmap.mapping.fit import FitParams
    from xdmap.mapping.observations import GateParams
    from xdmap.poses.graph import FusionParams
    from xdmap.poses.lidar_odometry import IcpParams
    from xdmap.render.xdmap_labels import LabelParams

    cfg = validate_config(_raw())
    sections = {ErrorModel: cfg["detector"]["simulated"], AssociationParams: cfg["mapping"]["association"],
                FacingParams: cfg["mapping"]["facing"], FitParams: cfg["mapping"]["fit"],
                GateParams: cfg["mapping"]["gate"], FusionParams: cfg["poses"]["fusion"],
                IcpParams: cfg["poses"]["icp"], LabelParams: cfg["labels"]}
    for cls, section in sections.items():
        for f in dataclasses.fields(cls):
            assert f.default == section[f.name], f"{cls.__name__}.{f.name}: {f.default} != schema {section[f.name]}"


def test_model_parameters_default_to_the_schema_defaults_and_paper_yaml_holds_the_papers():
    import dataclasses

    from xdmap.learn.cylinder3d import Cylinder3DParams
    from xdmap.learn.data import AugmentParams
    from xdmap.learn.range2d import PAPER, Mask2FormerParams
    from xdmap.learn.train import TrainParams

    raw = _raw()
    raw.pop("training")  # ci.yaml sizes its own
    training = validate_config(raw)["training"]
    assert Mask2FormerParams.from_config(training["semantic2d"]["model"]) == Mask2FormerParams()
    assert Cylinder3DParams.from_config(training["semantic3d"]["model"]) == Cylinder3DParams()
    assert AugmentParams.from_config(training["augment"]) == AugmentParams()
    for task in ("semantic2d", "panoptic2d", "semantic3d"):
        p = TrainParams.from_config(training[task])
        assert dataclasses.asdict(p) == {k: training[task][k] for k in dataclasses.asdict(p)}
    paper = load_config(REPO / "config" / "paper.yaml")["training"]
    assert Mask2FormerParams.from_config(paper["semantic2d"]["model"]) == PAPER
    assert Mask2FormerParams.from_config(paper["panoptic2d"]["model"]) == PAPER
    assert (paper["semantic2d"]["steps"], paper["semantic2d"]["batch_size"]) == (80000, 10)
    assert (paper["panoptic2d"]["steps"], paper["panoptic2d"]["batch_size"]) == (68000, 16)
    assert (paper["semantic2d"]["lr"], paper["semantic2d"]["backbone_multiplier"]) == (1e-4, 0.4)
    assert (paper["semantic3d"]["epochs"], paper["semantic3d"]["batch_size"], paper["semantic3d"]["lr"],
            paper["semantic3d"]["weight_decay"]) == (12, 16, 1e-3, 0.01)
    c3d = Cylinder3DParams.from_config(paper["semantic3d"]["model"])
    assert (c3d.grid.shape, c3d.init_size, c3d.point_mlp) == ((480, 360, 32), 32, (64, 128, 256, 256))


def test_training_variants_must_be_rendered():
    raw = _raw()
    raw["labels"] = {"variants": ["xdmap_r50_f10_mc"]}
    raw["training"] = {"semantic3d": {"variants": ["b2_r50_f10_mc"]}, "semantic2d": {"variants": []},
                       "panoptic2d": {"variants": []}}
    with pytest.raises(ConfigError, match=r"training.semantic3d.variants: b2_r50_f10_mc not in labels.variants"):
        validate_config(raw)


def test_a_zero_rate_variant_is_a_config_error():
    raw = _raw()
    raw["labels"] = {"variants": ["xdmap_r50_f10_mc", "xdmap_r50_f0_mc"]}
    with pytest.raises(ConfigError, match=r"labels.variants.1: variant 'xdmap_r50_f0_mc': .*expected both > 0"):
        validate_config(raw)


def test_duplicate_test_area_names_are_a_config_error():
    raw = _raw()
    area = dict(raw["split"]["test_areas"][0])
    raw["split"]["test_areas"] = [area, dict(area)]
    with pytest.raises(ConfigError, match=r"split.test_areas.1.name: '.*' names an earlier test area too"):
        validate_config(raw)


def test_paper_config_has_the_paper_sensor_sizes():
    cfg = load_config(REPO / "config" / "paper.yaml")
    assert (cfg["sensors"]["lidar"]["rows"], cfg["sensors"]["lidar"]["columns"]) == (128, 1812)
    assert (cfg["sensors"]["camera"]["width"], cfg["sensors"]["camera"]["height"]) == (4096, 1536)
    assert cfg["sensors"]["frame_rate_hz"] == 10
    # its label angles are the paper's one-pixel dilation and two-pixel minimum on that sensor
    lidar = cfg["sensors"]["lidar"]
    col_deg, row_deg = 360.0 / lidar["columns"], (lidar["fov_up_deg"] - lidar["fov_down_deg"]) / lidar["rows"]
    assert cfg["labels"]["dilate_deg"] == pytest.approx(col_deg, abs=1e-4)
    assert cfg["labels"]["min_area_deg2"] == pytest.approx(2 * col_deg * row_deg, abs=5e-3)


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda c: c["sensors"]["lidar"].__setitem__("rowz", 32), "sensors.lidar.rowz: unknown key (expected one of: columns,"),
        (lambda c: c.__setitem__("sequnces", {}), "sequnces: unknown key"),
        (lambda c: c["sensors"]["lidar"].__setitem__("rows", "many"), "sensors.lidar.rows: 'many' is not of type 'integer'"),
        (lambda c: c["sensors"]["lidar"].__setitem__("rows", 1), "sensors.lidar.rows: 1 is less than the minimum of 2"),
        (lambda c: c["sequences"]["ci_a"].__setitem__("city", "nowhere"), "sequences.ci_a.city: unknown city 'nowhere'"),
        (lambda c: c["sequences"]["ci_a"].__setitem__("route", [[0, 0], [9, 0]]), "sequences.ci_a.route.1: junction [9, 0] is off the grid"),
        (lambda c: c["sequences"].__setitem__("Bad-Name", c["sequences"]["ci_a"]), "does not match"),
        (lambda c: c["split"].pop("test_areas"), "split: 'test_areas' is a required property"),
        (lambda c: c["split"]["test_areas"][0].update(polygon=[[0, 0], [1, 1]]), "split.test_areas.0.polygon: [[0, 0], [1, 1]] is too short"),
        (lambda c: c["sensors"]["lidar"].update(fov_up_deg=-30), "sensors.lidar.fov_up_deg: expected > fov_down_deg"),
        (lambda c: c.__setitem__("detector", {"kind": "yolo"}), "detector.kind: 'yolo' is not one of"),
        (lambda c: c.__setitem__("detector", {"kind": "mask2former"}), "detector.mask2former.checkpoint: expected a local"),
        (lambda c: c.__setitem__("detector", {"kind": "imported"}), "detector.imported.json and png_dir: expected paths"),
        (lambda c: c.__setitem__("detector", {"simulated": {"miss_rate": 1.5}}), "detector.simulated.miss_rate: 1.5 is greater"),
        (lambda c: c.__setitem__("detector", {"mask2former": {"class_map": {"Pole": "lamp"}}}),
         "detector.mask2former.class_map"),
        (lambda c: c.__setitem__("poses", {"icp": {"voxel": 0.3}}), "poses.icp.voxel: unknown key (expected one of:"),
        (lambda c: c["sensors"]["lidar"].update(elevations_deg=[-5, 0, 5]),
         "sensors.lidar.elevations_deg: expected strictly decreasing elevations (row 0 highest), found [-5, 0, 5]"),
        (lambda c: c["sensors"]["lidar"].update(sweep_period_s=0.2),
         "sensors.lidar.sweep_period_s: expected <= 1 / sensors.frame_rate_hz = 0.1 s (longer sweeps overlap)"),
        (lambda c: c["split"].update(allow_train_near_test=False),
         "split.buffer_m: 20 m is below the paper's 100 m"),
        (lambda c: c["split"].update(object_leak="ignore"), "split.object_leak: 'ignore' is not one of"),
    ],
)
def test_bad_config_is_rejected_naming_the_key(edit, message):
    cfg = copy.deepcopy(_raw())
    edit(cfg)
    with pytest.raises(ConfigError) as err:
        validate_config(cfg, source="ci.yaml")
    assert message in str(err.value)
    assert str(err.value).startswith("ci.yaml: ")


def test_unreadable_yaml_names_the_file(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("seed: [unclosed\n")
    with pytest.raises(ConfigError, match="bad.yaml: not valid YAML"):
        load_config(bad)


def test_a_template_config_is_refused_unless_allowed(tmp_path, monkeypatch):
    from xdmap.config import ALLOW_TEMPLATES_ENV, refuse_templates

    plain, template = tmp_path / "plain.yaml", tmp_path / "template.yaml"
    plain.write_text("seed: 1\n# __use_yte__: true is only a comment here\n")
    template.write_text("__use_yte__: true\nseed: ?1 + 1\n")
    refuse_templates([plain])
    with pytest.raises(ConfigError, match=f"{template}: field '__use_yte__': expected a plain YAML config"):
        refuse_templates([plain, template])
    monkeypatch.setenv(ALLOW_TEMPLATES_ENV, "1")
    refuse_templates([template])


def test_sorting_the_keys_keeps_the_config_and_orders_every_mapping():
    from xdmap.workflow import sort_keys

    cfg = validate_config(_raw())
    before = copy.deepcopy(cfg)
    assert sort_keys(cfg) is cfg and cfg == before
    assert list(cfg) == sorted(cfg) and list(cfg["sensors"]["lidar"]) == sorted(cfg["sensors"]["lidar"])
    assert [a["name"] for a in cfg["split"]["test_areas"]] == [a["name"] for a in before["split"]["test_areas"]]
    assert list(cfg["split"]["test_areas"][0]) == sorted(cfg["split"]["test_areas"][0])


# ------------------------------------------------------------------ imported (KITTI-360) sequences

def _real(**edit):
    """config/kitti360.yaml with its one sequence's spec updated by ``edit``."""
    cfg = _raw("kitti360")
    cfg["sequences"]["k360_00"].update(edit)
    return cfg


def test_an_imported_sequence_keeps_its_keys_and_gets_no_simulated_defaults():
    cfg = validate_config(_real())
    spec = cfg["sequences"]["k360_00"]
    assert spec["source"] == "kitti360" and "speed_mps" not in spec and "route" not in spec
    assert spec["kitti360"] == {"root": "data/KITTI-360", "drive": "2013_05_28_drive_0000_sync", "columns": 2048,
                                "first": None, "last": None}
    assert validate_config(_raw("ci"))["sequences"]["ci_a"]["source"] == "simulated"


@pytest.mark.parametrize("edit, message", [
    ({"route": [[0, 0], [1, 0]]}, "sequences.k360_00.route: a simulated sequence's key"),
    ({"speed_mps": 10}, "sequences.k360_00.speed_mps: a simulated sequence's key"),
    ({"kitti360": None}, "sequences.k360_00.kitti360: expected the KITTI-360 folder"),
    ({"kitti360": {"root": "x", "drive": "2013_05_28_drive_0000_sync", "first": 9, "last": 3}},
     "sequences.k360_00.kitti360.last: expected >= first (9), found 3"),
    ({"kitti360": {"root": "x", "drive": "drive_0000"}}, "sequences.k360_00.kitti360.drive"),
])
def test_an_imported_sequence_with_a_wrong_key_is_refused_naming_it(edit, message):
    cfg = _real(**edit)
    if edit.get("kitti360", 0) is None:
        del cfg["sequences"]["k360_00"]["kitti360"]
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)")):
        validate_config(cfg)


def test_a_simulated_sequence_needs_a_route_and_no_kitti360_drive():
    cfg = _raw("ci")
    del cfg["sequences"]["ci_a"]["route"]
    with pytest.raises(ConfigError, match="sequences.ci_a.route: expected the junctions"):
        validate_config(cfg)
    cfg = _raw("ci")
    cfg["sequences"]["ci_a"]["kitti360"] = {"root": "x", "drive": "2013_05_28_drive_0000_sync"}
    with pytest.raises(ConfigError, match="sequences.ci_a.kitti360: expected no KITTI-360 drive"):
        validate_config(cfg)


def test_what_real_drives_lack_is_refused_with_the_reason():
    cases = []
    cfg = _real()
    cfg["detector"] = {"kind": "simulated"}
    cases.append((cfg, "detector.kind: 'simulated' needs the synthetic truth"))
    cfg = _real()
    cfg["sensors"]["frame_rate_hz"] = 5
    cases.append((cfg, "sensors.frame_rate_hz: expected 10, KITTI-360's rate"))
    cfg = _real()
    cfg["training"]["semantic3d"]["variants"] = ["xdmap_r50_f10_mc"]
    cases.append((cfg, "training.semantic3d.variants: models are evaluated against per-point truth"))
    cfg = _real(city="tiny")
    cfg["cities"] = _raw("ci")["cities"]
    cases.append((cfg, "sequences.k360_00.city: 'tiny' is a synthetic city"))
    for cfg, message in cases:
        with pytest.raises(ConfigError, match=message):
            validate_config(cfg)


def test_test_areas_may_name_the_world_of_imported_drives_and_training_needs_one():
    cfg = _real()
    cfg["split"]["test_areas"] = [{"name": "north", "city": "karlsruhe", "polygon": [[0, 0], [10, 0], [10, 10]]}]
    validate_config(cfg)
    cfg["split"]["test_areas"][0]["city"] = "paris"
    with pytest.raises(ConfigError, match="split.test_areas.0.city: unknown city 'paris' .expected one of: karlsruhe"):
        validate_config(cfg)
    cfg = _raw("ci")
    cfg["split"]["test_areas"] = []
    with pytest.raises(ConfigError, match="split.test_areas: models are trained, but no test area"):
        validate_config(cfg)


_OFF_ROUTE = [[-10, 60], [10, 60], [10, 80], [-10, 80]]  # round junction (0, 1), which no ci route drives


@pytest.mark.parametrize("polygon, message", [
    ([[120, 40], [170, 100], [170, 40], [120, 100]], r"edges 0 and 2 cross or touch .expected a simple polygon, not a bow-tie"),
    ([[120, 40], [170, 40], [145, 40]], "its vertices lie on one line, so it encloses no area"),
    ([[120, 40], [120.5, 40], [120.5, 40.5]], r"it encloses 0.125 m\^2 .expected at least 1 m\^2"),
    ([[120, 40], [170, 40], [170, 40], [120, 100]], "vertex 2 repeats vertex 1"),
    ([[1120, 40], [1170, 40], [1170, 100], [1120, 100]], "lies outside city 'tiny': its nearest road is 980 m away"),
    ([[-500, -500], [1500, -500], [1500, 1500], [-500, 1500]],
     r"split.test_areas: every route of sequences lies inside a test area or within split.buffer_m .20 m. of one, so "
     "no frame would train a model"),
    (_OFF_ROUTE, "split.test_areas: no simulated route comes within reach of a test area"),
])
def test_a_test_area_that_cannot_split_the_run_is_refused(polygon, message):
    raw = _raw()
    raw["split"]["test_areas"][0]["polygon"] = polygon
    with pytest.raises(ConfigError, match=message):
        validate_config(raw)


def test_an_area_off_every_route_is_accepted_beside_one_on_a_route_and_when_nothing_trains():
    """Only a certain failure is refused: an extra area that no route reaches holds no frames, which
    the split table shows; without models the test areas need no frames."""
    raw = _raw()
    raw["split"]["test_areas"].append({"name": "spare", "city": "tiny", "polygon": _OFF_ROUTE})
    validate_config(raw)
    raw = _raw()
    raw["split"]["test_areas"][0]["polygon"] = _OFF_ROUTE
    for task in ("semantic2d", "panoptic2d", "semantic3d"):
        raw["training"][task]["variants"] = []
    validate_config(raw)


@pytest.mark.parametrize("name", ["config", "ci"])
def test_simulated_drives_stay_within_the_slack_of_their_nominal_roads(name):
    """The config's route check stands on this: every point a simulated drive passes lies within
    the slack of the nominal grid roads of its route."""
    import numpy as np
    from scipy.spatial import cKDTree

    from xdmap.config import ROUTE_STEP_M, nominal_roads, route_slack_m
    from xdmap.sim.drive import city_from_config
    from xdmap.sim.trajectory import drive

    cfg = load_config(REPO / "config" / f"{name}.yaml")
    for seq in cfg["sequences"].values():
        g = cfg["cities"][seq["city"]]["grid"]
        slack = route_slack_m(cfg["cities"][seq["city"]])
        city = city_from_config(seq["city"], cfg)
        nodes = city.nodes
        nominal = np.stack([nodes["i"], nodes["j"]], axis=1) * g["block_m"]
        assert np.abs(nodes[["x", "y"]].to_numpy() - nominal).max() <= g["jitter_m"]
        path = drive(city, [tuple(r) for r in seq["route"]], seq["speed_mps"])
        gap, _ = cKDTree(nominal_roads(seq["route"], g["block_m"])).query(np.stack([path.x, path.y], axis=1))
        # the trajectory, sampled densely, within the slack less the sampling half-step it allows, with as
        # much margin again
        assert gap.max() <= slack - ROUTE_STEP_M, (seq, gap.max(), slack)


def test_a_seed_variant_that_no_task_trains_is_refused():
    raw = _raw()
    raw["training"]["seed_variants"] = ["b2_r30_f10_mc"]
    with pytest.raises(ConfigError, match=r"training.seed_variants.0: 'b2_r30_f10_mc' is not trained by any task, so "
                                          r"its 2 seeds would train nothing"):
        validate_config(raw)
