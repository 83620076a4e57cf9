"""Figures of the report that draw the workflow's own objects: the city, the split, the
reprojection of a map, label sizes and losses. Each returns a matplotlib Figure (what tests
inspect: its panels and the colours it shows); :func:`xdmap.plotting.save` writes it."""

from __future__ import annotations


import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from xdmap import labels
from xdmap.detect.masks import mask_of
from xdmap.plotting import class_colour, plt
from xdmap.sim.city import City


def city_map(city: City, routes: dict[str, pd.DataFrame], test_areas: list[dict]) -> Figure:
    """Bird's-eye view: roads, facades, objects by class, each sequence's route and the test areas."""
    fig, ax = plt.subplots(figsize=(10, 8), dpi=120)
    half = city.params.road_half_m
    for points in city.polylines.values():
        ax.plot(points[:, 0], points[:, 1], color="0.8", lw=2 * half * 0.35, solid_capstyle="round", zorder=1)
    objects = city.objects
    buildings = objects[objects["kind"] == "building"]
    for b in buildings.itertuples():
        d, n = np.array([np.cos(b.yaw), np.sin(b.yaw)]), np.array([-np.sin(b.yaw), np.cos(b.yaw)])
        corners = np.array([[b.x, b.y] + sx * b.length / 2 * d + sy * b.width / 2 * n
                            for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
        ax.fill(corners[:, 0], corners[:, 1], color="0.9", ec="0.75", lw=0.4, zorder=0)
    distractors = objects[objects["kind"].isin(["tree_trunk", "bollard", "parked_car"])]
    ax.scatter(distractors["x"], distractors["y"], s=3, c="0.55", label="distractors (trees, bollards, cars)", zorder=2)
    for label in labels.OBJECT_CLASSES:
        rows = objects[(objects["label"] == label) & (objects["kind"] != "mast_arm")]
        ax.scatter(rows["x"], rows["y"], s=6, color=class_colour(label), label=f"{labels.class_name(label)} ({len(rows)})", zorder=3)
    for name, poses in routes.items():
        ax.plot(poses["x"], poses["y"], lw=1.2, label=f"route {name}", zorder=4)
    for area in test_areas:
        poly = np.array(area["polygon"] + area["polygon"][:1])
        ax.plot(poly[:, 0], poly[:, 1], "k--", lw=1.2, zorder=5)
        ax.text(poly[:, 0].mean(), poly[:, 1].max() + 5, f"test: {area['name']}", ha="center", fontsize=8)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"City '{city.name}' ({city.edges['length'].sum() / 1000:.2f} km of road)")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    fig.tight_layout()
    return fig


SPLIT_COLOURS = {"train": "#2b6cb0", "buffer": "#a0aec0", "test": "#e53e3e"}


def split_map(splits: dict[str, pd.DataFrame], areas: list, buffer_m: float) -> Figure:
    """The geographic split (like the paper's Fig. 7) of every sequence ({sequence: split}): every
    frame's estimated position coloured by its split, one panel per city, with the test polygons
    and their buffer distance."""
    split = pd.concat(list(splits.values()), ignore_index=True)
    cities = sorted(split["city"].unique())
    fig, axes = plt.subplots(1, len(cities), figsize=(8 * len(cities), 7), dpi=120, squeeze=False)
    for ax, city in zip(axes[0], cities):
        part = split[split["city"] == city]
        for name, colour in SPLIT_COLOURS.items():
            rows = part[part["split"] == name]
            ax.scatter(rows["x"], rows["y"], s=4, color=colour, label=f"{name} ({len(rows)} frames)", zorder=2)
        evaluated = part[part["evaluate"]]
        ax.scatter(evaluated["x"], evaluated["y"], s=14, facecolors="none", edgecolors="k", lw=0.6,
                   label=f"evaluated ({len(evaluated)})", zorder=3)
        for area in (a for a in areas if a.city == city):
            poly = np.vstack([area.polygon, area.polygon[:1]])
            ax.plot(poly[:, 0], poly[:, 1], "k-", lw=1.2, zorder=4)
            # the buffer outline: points at buffer_m from the polygon
            lo, hi = area.polygon.min(0) - buffer_m - 5, area.polygon.max(0) + buffer_m + 5
            gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], 200), np.linspace(lo[1], hi[1], 200))
            d = area.distance(np.stack([gx.ravel(), gy.ravel()], axis=1)).reshape(gx.shape)
            ax.contour(gx, gy, d, levels=[buffer_m], colors="0.4", linestyles="--", linewidths=0.8, zorder=1)
            ax.text(poly[:, 0].mean(), poly[:, 1].max() + 3, f"test area {area.name}", ha="center", fontsize=8)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_title(f"Split in city '{city}' (dashed: buffer of {buffer_m:g} m)")
        ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    return fig


def reprojection(drive, table: pd.DataFrame, detections: pd.DataFrame, track, scores: pd.DataFrame,
                 max_range_m: float, n_images: int = 3) -> Figure:
    """A few images (those with the most scored instances): the detector's masks (left) and the
    map rendered into the camera (right), coloured by class (the paper's Fig. 2, bottom row)."""
    from xdmap.mapping.reproject import render_map

    frames = scores["frame"].value_counts().index[:n_images].tolist() if len(scores) else \
        drive.frames["frame"].iloc[: n_images].tolist()
    fig, axes = plt.subplots(max(len(frames), 1), 2, figsize=(14, 2.6 * max(len(frames), 1)), dpi=110, squeeze=False)
    class_of = dict(zip(table["element"], table["class"]))
    for row_axes, frame in zip(axes, frames):
        image = drive.image(int(frame)).astype(np.float32) / 255.0
        det_overlay = image.copy()
        for _, det in detections[detections["frame"] == frame].iterrows():
            m = mask_of(det)
            det_overlay[m] = 0.4 * det_overlay[m] + 0.6 * class_colour(int(det["class"]))
        T_wc = track.at(np.array([drive.trigger_time(int(frame))]))[0] @ drive.meta.T_vehicle_camera
        rendered = render_map(table, drive.meta.camera, T_wc, max_range_m)
        map_overlay = image.copy()
        for element in np.unique(rendered[rendered > 0]):
            m = rendered == element
            map_overlay[m] = 0.4 * map_overlay[m] + 0.6 * class_colour(int(class_of[element]))
        part = scores[scores["frame"] == frame]
        row_axes[0].imshow(det_overlay)
        row_axes[0].set_title(f"frame {frame}: detector (mean IoU {part['iou_detector'].mean():.2f})", fontsize=9)
        row_axes[1].imshow(map_overlay)
        row_axes[1].set_title(f"map reprojected (mean IoU {part['iou_map'].mean():.2f})", fontsize=9)
        for ax in row_axes:
            ax.axis("off")
    fig.tight_layout()
    return fig


def size_vs_distance(sizes: pd.DataFrame, bin_m: float = 10.0) -> Figure:
    """Boxplots of instance height and width in the range image (px) against distance (the
    paper's Fig. 8); sizes has columns distance_m, height_px, width_px."""
    fig, axes = plt.subplots(1, 2, figsize=(12, 4), dpi=110)
    bins = np.arange(0.0, max(float(sizes["distance_m"].max()) if len(sizes) else bin_m, bin_m) + bin_m, bin_m)
    groups = pd.cut(sizes["distance_m"], bins) if len(sizes) else pd.Series([], dtype="category")
    for ax, column in zip(axes, ("height_px", "width_px")):
        data = [sizes.loc[groups == g, column].to_numpy() for g in groups.cat.categories] if len(sizes) else []
        ax.boxplot(data if data else [[]], showfliers=False)
        ax.set_xticks(range(1, len(bins)), [f"{int(b)}-{int(b + bin_m)}" for b in bins[:-1]], rotation=45, fontsize=7)
        ax.set_xlabel("distance (m)")
        ax.set_ylabel(column.replace("_px", " (px)"))
    fig.suptitle("XD-MAP instances in the range image: size against distance")
    fig.tight_layout()
    return fig


def label_breakdown(by_distance: pd.DataFrame, losses: pd.DataFrame) -> Figure:
    """Per XD-MAP variant (rows): IoU by distance per class (2D dilated solid, undilated dashed,
    3D dotted), and the share of each class's truth pixels lost to each reason."""
    variants = sorted(set(by_distance["variant"]) | set(losses["variant"]))
    fig, axes = plt.subplots(max(len(variants), 1), 2, figsize=(13, 3.6 * max(len(variants), 1)), dpi=110,
                             squeeze=False)
    styles = {"2d": "-", "2d_undilated": "--", "3d": ":"}
    for row, variant in zip(axes, variants):
        ax = row[0]
        part = by_distance[by_distance["variant"] == variant]
        for c in labels.OBJECT_CLASSES:
            name = labels.class_name(c)
            for kind, style in styles.items():
                sel = part[(part["class"] == name) & (part["kind"] == kind)]
                ax.plot(sel["from_m"], sel["iou"], style, color=class_colour(c), marker=".",
                        label=f"{name} {kind}")
        ax.set(xlabel="distance from the sensor (m, bin start)", ylabel="IoU (%)", ylim=(0, 100),
               title=f"{variant}: label IoU by distance")
        ax.legend(fontsize=6, ncol=3)
        ax = row[1]
        lost = losses[(losses["variant"] == variant) & (losses["reason"] != "labelled")]
        reasons = list(dict.fromkeys(lost["reason"]))
        width = 0.8 / max(len(labels.OBJECT_CLASSES), 1)
        for j, c in enumerate(labels.OBJECT_CLASSES):
            sel = lost[lost["class"] == labels.class_name(c)].set_index("reason").reindex(reasons)
            ax.bar(np.arange(len(reasons)) + (j - 1) * width, sel["pixel_share"].fillna(0.0), width,
                   color=class_colour(c), label=labels.class_name(c))
        ax.set_xticks(np.arange(len(reasons)), reasons, rotation=30, ha="right", fontsize=7)
        ax.set(ylabel="truth pixels lost (% of the class)", title=f"{variant}: why 2D pixels are lost")
        ax.legend(fontsize=7)
    fig.tight_layout()
    return fig
