"""What the workflow asks for, computed from a validated config (tested in pytest): the final
targets, the label figures' sequence and variants, and the per-city selections."""

from __future__ import annotations

from pathlib import Path

from xdmap.config import imported_sequences  # noqa: F401 (the workflow's name for it too)
from xdmap.variants import TASKS

FIGURE_VARIANTS = ("xdmap_r50_f10_mc", "b1_r50_f10_mc", "b2_r50_f10_mc")


def sort_keys(node):
    """Sort the keys of every mapping in a config, in place (lists keep their order), and return
    it. Snakemake compares a rule's params as written, key order included, so without this a
    config whose keys were merely reordered would rerun every rule that takes a section."""
    if isinstance(node, dict):
        items = sorted((k, sort_keys(v)) for k, v in node.items())
        node.clear()
        node.update(items)
    elif isinstance(node, list):
        for item in node:
            sort_keys(item)
    return node
"""The label figures: XD-MAP first, then the baselines that are rendered."""


def figure_sequence(config: dict) -> str:
    """The sequence of the label figures: the first simulated one (they show the truth)."""
    return simulated_sequences(config)[0]


def simulated_sequences(config: dict) -> list[str]:
    """The sequences with the whole synthetic truth (true poses, per-point labels, camera ids): those
    that the pose, reprojection and label quality, the breakdown and the label figures score."""
    return [s for s, spec in config["sequences"].items() if spec["source"] == "simulated"]


def scored_sequences(config: dict) -> list[str]:
    """The sequences whose map is scored (rule map_quality): the simulated ones, and the imported
    ones whose download holds the drive's 3D boxes (data_3d_bboxes), which the import turns into
    truth/objects.parquet; an imported drive without them has no objects to score against."""
    from xdmap.drive.kitti360.layout import Layout

    def boxed(spec: dict) -> bool:
        return Layout(Path(spec["kitti360"]["root"]), spec["kitti360"]["drive"]).boxes is not None

    return [s for s, spec in config["sequences"].items() if spec["source"] == "simulated" or boxed(spec)]


def unscored_messages(config: dict, scored: list[str]) -> list[str]:
    """Why an imported sequence's map is not scored (one message per sequence that ``scored``, the
    :func:`scored_sequences`, leaves out)."""
    return [f"{s}: no data_3d_bboxes/{{train_full,train}}/{config['sequences'][s]['kitti360']['drive']}.xml under "
            f"{config['sequences'][s]['kitti360']['root']}: its map is not scored (map_quality)"
            for s in imported_sequences(config) if s not in scored]


def kitti360_sources(config: dict, seq: str) -> dict[str, str]:
    """The files and folders of a KITTI-360 download that a sequence's import reads (its rule's
    inputs: Snakemake names the one that is missing)."""
    from xdmap.drive.kitti360.layout import Kitti360Error, Layout

    spec = config["sequences"][seq]["kitti360"]
    layout = Layout(Path(spec["root"]), spec["drive"])
    try:
        oxts = layout.oxts
    except Kitti360Error:  # neither layout: Snakemake names the documented one as the missing input
        oxts = f"data_poses/{spec['drive']}/oxts"
    out = {"calibration": f"{spec['root']}/calibration", "scans": f"{spec['root']}/data_3d_raw/{spec['drive']}",
           "images": f"{spec['root']}/data_2d_raw/{spec['drive']}", "poses": f"{spec['root']}/{layout.poses}",
           "oxts": f"{spec['root']}/{oxts}"}
    if layout.boxes is not None:
        out["boxes"] = f"{spec['root']}/{layout.boxes}"
    return out


def figure_variants(config: dict) -> list[str]:
    """The variants the label figures show (empty: no label figures, as without a simulated sequence)."""
    variants = config["labels"]["variants"]
    if not simulated_sequences(config) or FIGURE_VARIANTS[0] not in variants:
        return []
    return [v for v in FIGURE_VARIANTS if v in variants]


def label_figure_inputs(config: dict) -> dict[str, object]:
    """The label figures' drive, poses and labels (empty where there are no label figures)."""
    if not figure_variants(config):
        return {}
    seq = figure_sequence(config)
    return {"drive": f"results/drives/{seq}", "poses": f"results/{seq}/poses.parquet",
            "labels": [f"results/labels/{v}/{seq}/labels.npz" for v in figure_variants(config)]}


def sequences_in_city(config: dict, city: str) -> list[str]:
    return [s for s, spec in config["sequences"].items() if spec["city"] == city and spec["source"] == "simulated"]


def map_cities(config: dict) -> list[str]:
    """The cities (the world frames named by the sequences' ``city``) that get a map of their own
    under ``mapping.scope: city``, in order; none under ``sequence``."""
    if config["mapping"]["scope"] != "city":
        return []
    return sorted({spec["city"] for spec in config["sequences"].values()})


def map_sequences(config: dict, city: str) -> list[str]:
    """The sequences, simulated or imported, whose detections a city's map gathers, in config order."""
    return [s for s, spec in config["sequences"].items() if spec["city"] == city]


def city_map_inputs(config: dict, city: str) -> dict[str, list[str]]:
    """The drives, detections and poses of every sequence of a city (the city map's inputs)."""
    seqs = map_sequences(config, city)
    return {"drives": [f"results/drives/{s}" for s in seqs],
            "detections": [f"results/{s}/detections.parquet" for s in seqs],
            "poses": [f"results/{s}/poses.parquet" for s in seqs]}


def _look_alike_maps(config: dict) -> list[tuple[str, str]]:
    """(the name a map is saved under, its folder) of every map the simulated sequences' candidates
    are in: the cities' under mapping.scope city, each sequence's own otherwise."""
    seqs = simulated_sequences(config)
    if config["mapping"]["scope"] == "city":
        return [(c, f"results/maps/{c}") for c in sorted({config["sequences"][s]["city"] for s in seqs})]
    return [(s, f"results/{s}") for s in seqs]


def look_alike_inputs(config: dict) -> dict[str, list[str]]:
    """The inputs of the look-alike ROC: each simulated sequence's drive and detections, and the
    maps with their rejected candidates (:func:`_look_alike_maps`, in the order of
    :func:`look_alike_map_of`)."""
    seqs, folders = simulated_sequences(config), [f for _, f in _look_alike_maps(config)]
    return {"drives": [f"results/drives/{s}" for s in seqs], "detections": [f"results/{s}/detections.parquet" for s in seqs],
            "maps": [f"{f}/map.parquet" for f in folders], "rejected": [f"{f}/map_rejected.parquet" for f in folders]}


def look_alike_map_of(config: dict) -> list[tuple[str, int]]:
    """Per simulated sequence, (the city or sequence its map is saved as, its position among
    :func:`look_alike_inputs`' maps)."""
    names = [name for name, _ in _look_alike_maps(config)]
    city = config["mapping"]["scope"] == "city"
    return [(name, names.index(name)) for name in
            (config["sequences"][s]["city"] if city else s for s in simulated_sequences(config))]


def test_areas(config: dict, city: str) -> list[dict]:
    """The test areas of one city (the split of a sequence depends on nothing else)."""
    return [a for a in config["split"]["test_areas"] if a["city"] == city]


def final_targets(config: dict) -> list[str]:
    """Every output of ``all``. What needs the synthetic truth (pose, reprojection and label quality,
    the breakdown, the label figures) covers the simulated sequences and is left out without one;
    the map quality covers the scored ones (:func:`scored_sequences`)."""
    seqs, simulated, scored = list(config["sequences"]), simulated_sequences(config), scored_sequences(config)
    targets = ["results/config.yaml"]
    targets += [f"results/{seq}/import.json" for seq in imported_sequences(config)]
    targets += [f"results/{seq}/drive_summary.json" for seq in seqs]
    targets += [f"results/figures/city_{city}.png" for city in config["cities"]]
    targets += [f"results/{seq}/detections.parquet" for seq in seqs]
    targets += ["results/tables/pose_quality.csv"] if simulated else []
    targets += ["results/split_check.json", "results/figures/split.png"]
    if config["mapping"]["scope"] == "city":
        targets += [f"results/maps/{city}/{name}" for city in map_cities(config) for name in ("map.parquet", "map.ply")]
        targets += [f"results/{seq}/map.parquet" for seq in seqs]
    else:
        targets += [f"results/{seq}/{name}" for seq in seqs for name in ("map.parquet", "map.ply")]
    targets += [f"results/figures/reprojection_{seq}.png" for seq in simulated]
    targets += ["results/tables/map_quality.csv"] if scored else []
    targets += ["results/tables/look_alike_roc.csv", "results/figures/look_alike_roc.png"] if simulated else []
    targets += ["results/tables/table1.csv"]
    targets += ["results/tables/reprojection.csv", "results/tables/label_quality.csv"] if simulated else []
    if config["evaluation"]["breakdown_variants"] and simulated:
        targets += ["results/tables/label_by_distance.csv", "results/tables/label_losses.csv",
                    "results/figures/label_breakdown.png"]
    # a simulated sequence's labels are all scored (label_quality); an imported one's are asked for
    targets += [f"results/labels/{v}/{seq}/labels.npz" for v in config["labels"]["variants"]
                for seq in imported_sequences(config)]
    targets += [f"results/exports/{v}/{seq}" for v in config["labels"]["export"] for seq in seqs]
    targets += [f"results/inputs/{mc}/{seq}/inputs.npz" for mc in ("mc", "nomc") for seq in seqs]
    if figure_variants(config):
        targets += ["results/figures/label_overlays.png", "results/figures/instance_size_vs_distance.png"]
    if any(config["training"][task]["variants"] for task in TASKS):
        targets += model_table_outputs() + loss_curves(config)
    if prediction_figure_variants(config):
        targets += ["results/figures/predictions.png", "results/figures/predictions_bev.png"]
    targets += [f"results/browser/{seq}" for seq in seqs]
    return targets




def model_seeds(config: dict, variant: str) -> int:
    """How many seeds a variant's models are trained with: training.seeds for the key comparisons
    (training.seed_variants), one otherwise."""
    training = config["training"]
    return training["seeds"] if variant in training["seed_variants"] else 1


def training_runs(config: dict) -> list[tuple[str, str, int]]:
    """(task, variant, seed index) of every model to train."""
    return [(task, v, k) for task in TASKS for v in config["training"][task]["variants"]
            for k in range(model_seeds(config, v))]


def model_metrics(config: dict) -> list[str]:
    return [f"results/metrics/{task}/{v}.json" for task in TASKS for v in config["training"][task]["variants"]]


def model_files(config: dict, task: str, variant: str) -> list[str]:
    return [f"results/models/{task}/{variant}/seed{k}/model.pt" for k in range(model_seeds(config, variant))]


def loss_curves(config: dict) -> list[str]:
    return [f"results/models/{t}/{v}/seed{k}/loss.png" for t, v, k in training_runs(config)]


def training_inputs(config: dict, variant: str) -> dict[str, list[str]]:
    """What a model of a variant trains on: every sequence's network inputs (the variant's MC),
    labels, split, drive and poses."""
    from xdmap.variants import Variant

    mc = "mc" if Variant.parse(variant).motion_compensation else "nomc"
    seqs = list(config["sequences"])
    return {"inputs": [f"results/inputs/{mc}/{s}/inputs.npz" for s in seqs],
            "labels": [f"results/labels/{variant}/{s}/labels.npz" for s in seqs],
            "splits": [f"results/{s}/split.parquet" for s in seqs],
            "drives": [f"results/drives/{s}" for s in seqs],
            "poses": [f"results/{s}/poses.parquet" for s in seqs]}


def evaluation_inputs(config: dict, task: str, variant: str) -> dict[str, list[str]]:
    """What evaluating a variant's models reads: its models, and the inputs of the training
    rule with the reference variant's labels (the paper's protocol), and its own labels
    (``own_labels``, for the diagnostics on its training frames)."""
    out = training_inputs(config, variant)
    out["own_labels"] = list(out["labels"])
    ref = config["training"]["reference_variant"]
    out["labels"] = [f"results/labels/{ref}/{s}/labels.npz" for s in config["sequences"]]
    out["models"] = model_files(config, task, variant)
    return out


MODEL_TABLES = ("table2", "table2_protocol", "table3", "table3_protocol")


def model_table_outputs() -> list[str]:
    return [f"results/tables/{t}.{ext}" for t in MODEL_TABLES for ext in ("csv", "md", "tex")] + \
        ["results/tables/claims.csv", "results/tables/claims.md"]


def prediction_figure_variants(config: dict) -> list[str]:
    """The variants of the prediction figures (XD-MAP, then B2) among those with 2D semantic
    models; empty (no figures) without an XD-MAP one."""
    trained = config["training"]["semantic2d"]["variants"]
    shown = [v for v in ("xdmap_r50_f10_mc", "b2_r50_f10_mc") if v in trained]
    return shown if shown and shown[0] == "xdmap_r50_f10_mc" else []


def prediction_figure_inputs(config: dict) -> dict[str, list[str]]:
    shown = prediction_figure_variants(config)
    seqs = list(config["sequences"])
    out = {"inputs": [f"results/inputs/mc/{s}/inputs.npz" for s in seqs],
           "labels": [f"results/labels/{v}/{s}/labels.npz" for v in shown for s in seqs],
           "splits": [f"results/{s}/split.parquet" for s in seqs],
           "drives": [f"results/drives/{s}" for s in seqs],
           "poses": [f"results/{s}/poses.parquet" for s in seqs],
           "predictions_2d": [f"results/predictions/semantic2d/{v}" for v in shown]}
    if "xdmap_r50_f10_mc" in config["training"]["semantic3d"]["variants"]:
        out["predictions_3d"] = ["results/predictions/semantic3d/xdmap_r50_f10_mc"]
    return out


def training_params(config: dict, task: str) -> dict:
    """The config a training job reads: its task's section, the augmentations, device and threads
    (only these, so that a change elsewhere, e.g. the number of seeds, retrains nothing)."""
    t = config["training"]
    return {task: t[task], "augment": t["augment"], "device": t["device"], "threads": t["threads"]}


def mapping_params(config: dict) -> dict:
    """The mapping section without ``threads``: the map is the same for any count, so a change
    of it refits nothing."""
    return {k: v for k, v in config["mapping"].items() if k != "threads"}


def browser_inputs(config: dict, seq: str) -> dict[str, object]:
    """What a sequence's frame browser reads: its drive, poses, split and map, the labels of the
    browser's variant and baselines, and the variant's 2D semantic predictions where it is trained."""
    b = config["browser"]
    out = {"drive": f"results/drives/{seq}", "poses": f"results/{seq}/poses.parquet",
           "split": f"results/{seq}/split.parquet", "map": f"results/{seq}/map.parquet",
           "labels": f"results/labels/{b['variant']}/{seq}/labels.npz",
           "baselines": [f"results/labels/{v}/{seq}/labels.npz" for v in b["baselines"]]}
    if b["variant"] in config["training"]["semantic2d"]["variants"]:
        out["predictions"] = f"results/predictions/semantic2d/{b['variant']}"
    return out


def label_params(config: dict) -> dict:
    """The labels section without ``chunks`` (the labels are the same for any count, so a change
    of it renders nothing again), and whether an empty map may be rendered (mapping.allow_empty)."""
    return {**{k: v for k, v in config["labels"].items() if k != "chunks"},
            "allow_empty_map": config["mapping"]["allow_empty"]}


def evaluation_params(config: dict) -> dict:
    t = config["training"]
    return {k: t[k] for k in ("device", "threads", "reference_variant", "bootstrap_samples", "inference",
                              "diagnostic_frames")}
