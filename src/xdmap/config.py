"""Configuration: validated against the schema, defaults filled in.

The schema ships inside the package (``xdmap/schemas/config.schema.yaml``, package data), so
an installed xdmap validates configs outside the checkout; ``workflow/schemas/`` links to it
for Snakemake readers.

A typo or a wrong type fails at start with a message that names the key path and what was
expected, e.g. ``config: sensors.lidar.rowz: unknown key (expected one of: columns, ...)``.
The algorithms never see this tree: each stage has a small factory that unpacks its
section into typed arguments.
"""

from __future__ import annotations

import copy
import os
import re
from importlib import resources
from pathlib import Path
from typing import Any, Iterable

import jsonschema
import numpy as np
import yaml

from xdmap.drive.kitti360.layout import FRAME_RATE_HZ as KITTI360_RATE_HZ
from xdmap.geometry import polygons
from xdmap.variants import TASKS, Variant

PAPER_BUFFER_M = 100.0
"""The paper's split buffer (m); a shorter split.buffer_m needs split.allow_train_near_test."""

SCHEMA = "schemas/config.schema.yaml"

MIN_TEST_AREA_M2 = 1.0
"""The least area (m^2) a test-area polygon must enclose."""

ROUTE_SLACK_M = 5.0
"""Beyond junction jitter, road bulge and lanes: how far (m) a simulated drive may leave the
nominal grid road it follows (its corners are smoothed)."""

ROUTE_STEP_M = 2.0
"""Spacing (m) of the points sampled along nominal grid roads."""


class ConfigError(ValueError):
    """The configuration violates its schema or refers to something that does not exist."""


ALLOW_TEMPLATES_ENV = "XDMAP_ALLOW_YTE"
_YTE_ON = re.compile(r"^__use_yte__\s*:\s*(true|True|TRUE|yes|on)\s*(#.*)?$", re.M)


def refuse_templates(paths: Iterable[str | Path]) -> None:
    """Refuse a config file that is a YTE template (a top-level ``__use_yte__: true``) unless the
    environment sets XDMAP_ALLOW_YTE=1: Snakemake evaluates such a file's ``?`` expressions as
    Python when it loads it, so a shared config would run code. Snakemake has loaded the files
    (and run any expression) before the workflow can look: the error says so, for the user to
    check what ran."""
    if os.environ.get(ALLOW_TEMPLATES_ENV) == "1":
        return
    for path in paths:
        try:
            text = Path(path).read_text()
        except (OSError, UnicodeDecodeError):
            continue  # Snakemake read it: a file it could not read stopped it already
        if _YTE_ON.search(text):
            raise ConfigError(f"{path}: field '__use_yte__': expected a plain YAML config, found a YTE template "
                              "(__use_yte__: true), whose ?-expressions Snakemake evaluated as Python when it loaded "
                              f"the file, before this check; check what it ran. Set {ALLOW_TEMPLATES_ENV}=1 to use "
                              "templates knowingly")


def _with_defaults(validator_class: type) -> type:
    """A validator that fills each missing property with its schema default before descending."""
    validate_properties = validator_class.VALIDATORS["properties"]

    def set_defaults(validator, properties, instance, schema):
        if isinstance(instance, dict):
            for name, sub in properties.items():
                if "default" in sub and name not in instance:
                    instance[name] = copy.deepcopy(sub["default"])
        yield from validate_properties(validator, properties, instance, schema)

    return jsonschema.validators.extend(validator_class, {"properties": set_defaults})


def _describe(error: jsonschema.ValidationError) -> str:
    path = ".".join(str(p) for p in error.absolute_path) or "<top level>"
    if error.validator == "additionalProperties" and isinstance(error.instance, dict):
        allowed = sorted(error.schema.get("properties", {}))
        unknown = sorted(set(error.instance) - set(allowed))
        keys = ", ".join(f"{path}.{k}" if error.absolute_path else k for k in unknown)
        return f"{keys}: unknown key (expected one of: {', '.join(allowed)})"
    if error.validator == "required":
        return f"{path}: {error.message}"
    expected = error.schema.get("description")
    hint = f" ({expected})" if expected and error.validator in ("type", "pattern", "enum") else ""
    return f"{path}: {error.message}{hint}"


def load_schema(path: str | Path | None = None) -> dict:
    """The config schema: the package's own (package data), or the file at ``path``."""
    text = Path(path).read_text() if path is not None else resources.files("xdmap").joinpath(SCHEMA).read_text()
    return yaml.safe_load(text)


def validate_config(config: dict[str, Any], schema: dict | None = None, source: str = "config") -> dict[str, Any]:
    """Validate ``config`` in place, filling defaults; raise ConfigError naming the key path.

    Beyond the schema, checks each sequence's source (simulated: a route; kitti360: a drive, and
    what real drives lack) and the cross references: simulated sequences name existing cities,
    test areas name a city or an imported world, route junctions lie on the city grid.
    """
    schema = load_schema() if schema is None else schema
    given = _given_sequence_keys(config)
    validator_class = _with_defaults(jsonschema.validators.validator_for(schema))
    errors = sorted(validator_class(schema).iter_errors(config), key=lambda e: list(map(str, e.absolute_path)))
    if errors:
        raise ConfigError(f"{source}: " + "\n  ".join(_describe(e) for e in errors))
    _check_sources(config, given, source)
    _check_references(config, source)
    return config


SIMULATED_ONLY = ("route", "speed_mps")
"""The keys of a sequence that only a simulated one reads."""


def _given_sequence_keys(config: dict) -> dict[str, set]:
    """The keys each sequence sets itself, before the schema's defaults fill the rest."""
    seqs = config.get("sequences") if isinstance(config, dict) else None
    return {n: set(s) for n, s in seqs.items() if isinstance(s, dict)} if isinstance(seqs, dict) else {}


def imported_sequences(config: dict) -> list[str]:
    """The sequences of a validated config that are imported (source kitti360), in order."""
    return [n for n, s in config["sequences"].items() if s["source"] == "kitti360"]


def _check_sources(config: dict, given: dict[str, set], source: str) -> None:
    """Each sequence has the keys of its source and no other's; imported drives are real: no
    synthetic truth for the simulated detector or the models' evaluation, and KITTI-360's 10 Hz."""
    imported = imported_sequences(config)
    for name, seq in config["sequences"].items():
        key = f"{source}: sequences.{name}"
        if seq["source"] == "kitti360":
            if "kitti360" not in seq:
                raise ConfigError(f"{key}.kitti360: expected the KITTI-360 folder and drive (root, drive) of a "
                                  "kitti360 sequence")
            stray = sorted(given.get(name, set()) & set(SIMULATED_ONLY))
            if stray:
                raise ConfigError(f"{key}.{stray[0]}: a simulated sequence's key (expected none of "
                                  f"{', '.join(SIMULATED_ONLY)} where source is kitti360)")
            seq.pop("speed_mps")  # the schema's default; an imported drive has its own speed
            first, last = seq["kitti360"]["first"], seq["kitti360"]["last"]
            if first is not None and last is not None and last < first:
                raise ConfigError(f"{key}.kitti360.last: expected >= first ({first}), found {last}")
        else:
            if "kitti360" in seq:
                raise ConfigError(f"{key}.kitti360: expected no KITTI-360 drive where source is simulated "
                                  "(set source: kitti360 to import it)")
            if "route" not in seq:
                raise ConfigError(f"{key}.route: expected the junctions a simulated sequence drives through")
    if not imported:
        return
    names = ", ".join(imported)
    if config["detector"]["kind"] == "simulated":
        raise ConfigError(f"{source}: detector.kind: 'simulated' needs the synthetic truth that the imported "
                          f"sequences ({names}) lack (expected mask2former or imported)")
    if config["sensors"]["frame_rate_hz"] != KITTI360_RATE_HZ:
        raise ConfigError(f"{source}: sensors.frame_rate_hz: expected {KITTI360_RATE_HZ:g}, KITTI-360's rate "
                          f"(sequences {names} are imported; the label variants' rates are fractions of it), "
                          f"found {config['sensors']['frame_rate_hz']:g}")
    for task in TASKS:
        if config["training"][task]["variants"]:
            raise ConfigError(f"{source}: training.{task}.variants: models are evaluated against per-point truth, "
                              f"which the imported sequences ({names}) lack (expected [] in a config with "
                              "kitti360 sequences)")


def _check_references(config: dict, source: str) -> None:
    cities = config["cities"]
    worlds = {s["city"] for s in config["sequences"].values() if s["source"] == "kitti360"}
    for name, seq in config["sequences"].items():
        if seq["source"] == "kitti360":
            if seq["city"] in cities:
                raise ConfigError(f"{source}: sequences.{name}.city: '{seq['city']}' is a synthetic city (expected "
                                  "a name of the real world frame of an imported sequence, not a key of cities)")
            continue
        if seq["city"] not in cities:
            raise ConfigError(f"{source}: sequences.{name}.city: unknown city '{seq['city']}' (expected one of: {', '.join(cities)})")
        grid = cities[seq["city"]]["grid"]
        for k, (i, j) in enumerate(seq["route"]):
            if i >= grid["nx"] or j >= grid["ny"]:
                raise ConfigError(
                    f"{source}: sequences.{name}.route.{k}: junction [{i}, {j}] is off the grid "
                    f"(expected 0 <= i < {grid['nx']}, 0 <= j < {grid['ny']})"
                )
    names = set()
    for k, area in enumerate(config["split"]["test_areas"]):
        problem = polygons.defect(np.asarray(area["polygon"], np.float64), MIN_TEST_AREA_M2)
        if problem:
            raise ConfigError(f"{source}: split.test_areas.{k}.polygon: {area['polygon']} cannot bound a test area: "
                              f"{problem}")
        if area["city"] not in cities and area["city"] not in worlds:
            known = ", ".join([*cities, *sorted(worlds)])
            raise ConfigError(f"{source}: split.test_areas.{k}.city: unknown city '{area['city']}' (expected one of: {known})")
        if area["name"] in names:
            raise ConfigError(f"{source}: split.test_areas.{k}.name: '{area['name']}' names an earlier test area too "
                              "(expected a name per area: the split and its tables are keyed by it)")
        names.add(area["name"])
    split = config["split"]
    if split["buffer_m"] < PAPER_BUFFER_M and not split["allow_train_near_test"]:
        raise ConfigError(f"{source}: split.buffer_m: {split['buffer_m']:g} m is below the paper's {PAPER_BUFFER_M:g} m: "
                          "train frames would see test-area objects from close by (expected >= "
                          f"{PAPER_BUFFER_M:g}, or split.allow_train_near_test: true to accept that)")
    _check_variants(config, source)
    _check_test_areas_on_the_grid(config, source)
    detector = config["detector"]
    if detector["kind"] == "mask2former" and detector["mask2former"]["checkpoint"] is None:
        raise ConfigError(f"{source}: detector.mask2former.checkpoint: expected a local checkpoint directory "
                          "(detector.kind is mask2former)")
    if detector["kind"] == "imported" and None in (detector["imported"]["json"], detector["imported"]["png_dir"]):
        raise ConfigError(f"{source}: detector.imported.json and png_dir: expected paths with {{seq}} "
                          "(detector.kind is imported)")
    for key, chosen in (("labels.export", config["labels"]["export"]),
                        ("evaluation.breakdown_variants", config["evaluation"]["breakdown_variants"])):
        missing = [v for v in chosen if v not in config["labels"]["variants"]]
        if missing:
            raise ConfigError(f"{source}: {key}: {', '.join(missing)} not in labels.variants "
                              "(expected variants that are rendered)")
    _check_training(config, source)
    _check_browser(config, source)
    lidar = config["sensors"]["lidar"]
    if lidar["elevations_deg"] is None and lidar["fov_up_deg"] <= lidar["fov_down_deg"]:
        raise ConfigError(f"{source}: sensors.lidar.fov_up_deg: expected > fov_down_deg ({lidar['fov_down_deg']})")
    elevations = lidar["elevations_deg"]
    if elevations is not None and any(b >= a for a, b in zip(elevations, elevations[1:])):
        raise ConfigError(f"{source}: sensors.lidar.elevations_deg: expected strictly decreasing elevations (row 0 "
                          f"highest), found {elevations}")
    if lidar["sweep_period_s"] > 1.0 / config["sensors"]["frame_rate_hz"] + 1e-9:
        raise ConfigError(f"{source}: sensors.lidar.sweep_period_s: expected <= 1 / sensors.frame_rate_hz = "
                          f"{1.0 / config['sensors']['frame_rate_hz']:g} s (longer sweeps overlap), "
                          f"found {lidar['sweep_period_s']:g}")
    if lidar["max_range_m"] <= lidar["min_range_m"]:
        raise ConfigError(f"{source}: sensors.lidar.max_range_m: expected > min_range_m ({lidar['min_range_m']})")


def _check_variants(config: dict, source: str) -> None:
    """The rendered variants' names parse (a zero range or rate passes the schema's pattern); every
    other variant list must name rendered ones (checked after this), except the seed variants."""
    lists = {"labels.variants": config["labels"]["variants"], "training.seed_variants": config["training"]["seed_variants"]}
    for key, names in lists.items():
        for k, name in enumerate(names):
            try:
                Variant.parse(name)
            except ValueError as err:
                raise ConfigError(f"{source}: {key}.{k}: {err}") from None


def _grid_xy(ij: np.ndarray, block_m: float) -> np.ndarray:
    """Nominal positions (m) of grid junctions [N,2] (i, j): xdmap.sim.city places junction (i, j)
    at (i, j) * block_m, jittered by up to jitter_m per axis (a test keeps the two in step)."""
    return np.asarray(ij, np.float64) * block_m


def nominal_roads(route: list, block_m: float, step_m: float = ROUTE_STEP_M) -> np.ndarray:
    """[N,2] points every ``step_m`` (m) along the nominal grid roads that a simulated route may
    drive: a leg along one grid row or column follows it; a leg that changes both i and j takes
    some shortest path, which uses only roads inside the leg's box of junctions, so all of those
    are included. A superset of the route, before jitter, bulges and lanes."""
    points = []
    for (i0, j0), (i1, j1) in zip(route[:-1], route[1:]):
        (ia, ib), (ja, jb) = sorted((i0, i1)), sorted((j0, j1))
        ends = [((ia, j), (ib, j)) for j in range(ja, jb + 1)] + [((i, ja), (i, jb)) for i in range(ia, ib + 1)]
        for a, b in ends:
            a, b = _grid_xy(a, block_m), _grid_xy(b, block_m)
            n = max(int(np.ceil(np.linalg.norm(b - a) / step_m)), 1)
            points.append(a + np.linspace(0.0, 1.0, n + 1)[:, None] * (b - a))
    return np.concatenate(points)


def route_slack_m(city: dict) -> float:
    """How far (m) a simulated drive may lie from the nearest point sampled on its nominal roads
    (:func:`nominal_roads`), for a validated ``cities`` entry: junction jitter (per axis, so x
    sqrt 2), road bulge, two lanes, :data:`ROUTE_SLACK_M` for smoothed corners, and half the
    sampling step."""
    g = city["grid"]
    return (np.sqrt(2.0) * g["jitter_m"] + g["curve_m"] + 2.0 * city["road"]["lane_width_m"] + ROUTE_SLACK_M
            + ROUTE_STEP_M / 2.0)


def _check_test_areas_on_the_grid(config: dict, source: str) -> None:
    """Test areas of a synthetic city must come near its roads; when models train, the simulated
    drives must hold test frames and training frames. Checked on the nominal grid with a slack
    (jitter, bulge, lanes, smoothed corners) so that only a certain failure is refused; the split
    itself (xdmap.split.check_split) refuses an empty split that this cannot foresee, e.g. of
    imported drives, whose positions are known only after their poses."""
    cities, split = config["cities"], config["split"]
    areas = split["test_areas"]
    if not areas:
        return
    slack = {name: route_slack_m(c) for name, c in cities.items()}
    for k, area in enumerate(areas):
        city = cities.get(area["city"])
        if city is None:
            continue  # an imported world
        g = city["grid"]
        roads = nominal_roads([[0, 0], [g["nx"] - 1, g["ny"] - 1]], g["block_m"])
        gap = float(polygons.distance(np.asarray(area["polygon"], np.float64), roads).min())
        if gap > slack[area["city"]]:
            span = (g["nx"] - 1) * g["block_m"], (g["ny"] - 1) * g["block_m"]
            raise ConfigError(f"{source}: split.test_areas.{k}.polygon: lies outside city '{area['city']}': its nearest "
                              f"road is {gap:.0f} m away (expected an area within {slack[area['city']]:.0f} m of a road; "
                              f"the city's junctions span x 0 to {span[0]:g} m, y 0 to {span[1]:g} m)")
    trained = any(config["training"][t]["variants"] for t in TASKS)
    if not trained or any(s["source"] != "simulated" for s in config["sequences"].values()):
        return
    has_test = has_train = False
    for seq in config["sequences"].values():
        here = [np.asarray(a["polygon"], np.float64) for a in areas if a["city"] == seq["city"]]
        xy = nominal_roads(seq["route"], cities[seq["city"]]["grid"]["block_m"])
        d = np.min([polygons.signed_distance(p, xy) for p in here], axis=0) if here else np.full(len(xy), np.inf)
        tol = slack[seq["city"]]  # a frame lies within tol of some point: its distance is within tol of theirs
        has_test |= bool((d <= tol).any())
        has_train |= bool((d > split["buffer_m"] - tol).any())
    if not has_test:
        raise ConfigError(f"{source}: split.test_areas: no simulated route comes within reach of a test area, so no "
                          "frame would be a test frame to evaluate the models on (expected an area on a route of "
                          "sequences)")
    if not has_train:
        raise ConfigError(f"{source}: split.test_areas: every route of sequences lies inside a test area or within "
                          f"split.buffer_m ({split['buffer_m']:g} m) of one, so no frame would train a model "
                          "(expected a smaller area, or a route that leaves it)")


def _check_training(config: dict, source: str) -> None:
    """Training variants must be rendered; the protocol's reference must be too when anything trains."""
    training, rendered = config["training"], config["labels"]["variants"]
    trained = False
    for task in TASKS:
        variants = training[task]["variants"]
        trained |= bool(variants)
        missing = [v for v in variants if v not in rendered]
        if missing:
            raise ConfigError(f"{source}: training.{task}.variants: {', '.join(missing)} not in labels.variants "
                              "(expected variants that are rendered)")
        if len(set(variants)) != len(variants):
            raise ConfigError(f"{source}: training.{task}.variants: a variant is listed twice ({variants})")
    every = {v for task in TASKS for v in training[task]["variants"]}
    for k, name in enumerate(training["seed_variants"] if trained else []):
        if name not in every:
            raise ConfigError(f"{source}: training.seed_variants.{k}: '{name}' is not trained by any task, so its "
                              f"{training['seeds']} seeds would train nothing (expected a variant of "
                              "training.<task>.variants)")
    if trained and not config["split"]["test_areas"]:
        raise ConfigError(f"{source}: split.test_areas: models are trained, but no test area holds frames to "
                          "evaluate them on (expected at least one area, or no training variants)")
    if trained and training["reference_variant"] not in rendered:
        raise ConfigError(f"{source}: training.reference_variant: '{training['reference_variant']}' not in "
                          "labels.variants (expected the XD-MAP variant whose test-frame labels are the reference)")


def _check_browser(config: dict, source: str) -> None:
    """The browser's variant and baselines are rendered, at most one of each baseline method."""
    browser, rendered = config["browser"], config["labels"]["variants"]
    for key, names in (("variant", [browser["variant"]]), ("baselines", browser["baselines"])):
        missing = [v for v in names if v not in rendered]
        if missing:
            raise ConfigError(f"{source}: browser.{key}: {', '.join(missing)} not in labels.variants "
                              "(expected variants that are rendered)")
    methods = [name.split("_")[0] for name in browser["baselines"]]
    if len(set(methods)) != len(methods):
        raise ConfigError(f"{source}: browser.baselines: {browser['baselines']} (expected at most one B1 and one B2)")


def load_config(path: str | Path) -> dict[str, Any]:
    """Read and validate a YAML config file."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        raise ConfigError(f"{path}: not valid YAML: {err}") from err
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level, found {type(data).__name__}")
    return validate_config(data, source=str(path))


def save_config(path: str | Path, config: dict) -> None:
    """The effective configuration (validated, defaults filled in) beside the results, atomically."""
    from xdmap import io  # pandas and pyarrow: not for the Snakefile's parse, which imports this module

    io.save_yaml(path, dict(config))


def reference_markdown(schema: dict | None = None) -> str:
    """The config reference (docs/config.md) generated from the schema: key path, type, default, meaning."""
    schema = load_schema() if schema is None else schema
    defs = schema.get("$defs", {})
    lines = ["| key | type | default | meaning |", "|---|---|---|---|"]

    def resolve(node: dict) -> dict:
        while "$ref" in node:
            extra = {k: v for k, v in node.items() if k != "$ref"}
            node = {**defs[node["$ref"].split("/")[-1]], **extra}
        return node

    def walk(node: dict, path: str) -> None:
        node = resolve(node)
        if path:
            kind = node.get("type", "object")
            kind = "/".join(kind) if isinstance(kind, list) else kind
            default = f"`{node['default']}`" if "default" in node and node["default"] != {} else ""
            text = " ".join(str(node.get("description", "")).split())
            lines.append(f"| `{path}` | {kind} | {default} | {text} |")
        for name, sub in node.get("properties", {}).items():
            walk(sub, f"{path}.{name}" if path else name)
        extra = node.get("additionalProperties")
        if isinstance(extra, dict):
            walk(extra, f"{path}.<id>")
        items = node.get("items")
        if isinstance(items, dict) and "properties" in resolve(items):
            walk(items, f"{path}[]")

    walk(schema, "")
    return "\n".join(lines)


if __name__ == "__main__":
    print(reference_markdown())
