"""What the workflow asks for: target lists computed from a validated config (tested in pytest)."""

from __future__ import annotations


def final_targets_for(config: dict) -> list[str]:
    targets = ["results/config.yaml"]
    targets += [f"results/{seq}/drive_summary.json" for seq in config["sequences"]]
    targets += [f"results/figures/city_{city}.png" for city in config["cities"]]
    targets += [f"results/{seq}/detections.parquet" for seq in config["sequences"]]
    targets += ["results/tables/pose_quality.csv", "results/split.parquet", "results/figures/split.png"]
    targets += [f"results/{seq}/{name}" for seq in config["sequences"] for name in ("map.parquet", "map.ply")]
    targets += [f"results/figures/reprojection_{seq}.png" for seq in config["sequences"]]
    targets += ["results/tables/map_quality.csv", "results/tables/table1.csv", "results/tables/reprojection.csv"]
    targets += ["results/tables/label_quality.csv"]
    targets += [f"results/exports/{v}/{seq}" for v in config["labels"]["export"] for seq in config["sequences"]]
    targets += [f"results/inputs/{mc}/{seq}/inputs.npz" for mc in ("mc", "nomc") for seq in config["sequences"]]
    if "xdmap_r50_f10_mc" in config["labels"]["variants"]:
        targets += ["results/figures/label_overlays.png", "results/figures/instance_size_vs_distance.png"]
    return targets
