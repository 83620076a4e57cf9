"""What the workflow asks for, computed from a validated config (tested in pytest): the final
targets, the label figures' sequence and variants, and the per-city selections."""

from __future__ import annotations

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
    """The sequence of the label figures: the first one."""
    return next(iter(config["sequences"]))


def figure_variants(config: dict) -> list[str]:
    """The variants the label figures show (empty: no label figures)."""
    variants = config["labels"]["variants"]
    return [v for v in FIGURE_VARIANTS if v in variants] if FIGURE_VARIANTS[0] in variants else []


def sequences_in_city(config: dict, city: str) -> list[str]:
    return [s for s, spec in config["sequences"].items() if spec["city"] == city]


def test_areas(config: dict, city: str) -> list[dict]:
    """The test areas of one city (the split of a sequence depends on nothing else)."""
    return [a for a in config["split"]["test_areas"] if a["city"] == city]


def final_targets(config: dict) -> list[str]:
    seqs = list(config["sequences"])
    targets = ["results/config.yaml"]
    targets += [f"results/{seq}/drive_summary.json" for seq in seqs]
    targets += [f"results/figures/city_{city}.png" for city in config["cities"]]
    targets += [f"results/{seq}/detections.parquet" for seq in seqs]
    targets += ["results/tables/pose_quality.csv", "results/split_check.json", "results/figures/split.png"]
    targets += [f"results/{seq}/{name}" for seq in seqs for name in ("map.parquet", "map.ply")]
    targets += [f"results/figures/reprojection_{seq}.png" for seq in seqs]
    targets += ["results/tables/map_quality.csv", "results/tables/table1.csv", "results/tables/reprojection.csv"]
    targets += ["results/tables/label_quality.csv"]
    targets += [f"results/exports/{v}/{seq}" for v in config["labels"]["export"] for seq in seqs]
    targets += [f"results/inputs/{mc}/{seq}/inputs.npz" for mc in ("mc", "nomc") for seq in seqs]
    if figure_variants(config):
        targets += ["results/figures/label_overlays.png", "results/figures/instance_size_vs_distance.png"]
    return targets
