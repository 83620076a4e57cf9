"""The schemas of the workflow's result tables and records: each file's columns with their
Arrow types, its identity keys and the value rules checked on save and on read (the registry in
the package's docstring says who writes and who reads each)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pyarrow as pa

from xdmap import labels
from xdmap.artifacts.core import RecordArtifact, TableArtifact, first_bad
from xdmap.geometry.primitives import PLATE_SHAPES


def _map_values(table: pd.DataFrame, path) -> None:
    """A map's values: known classes and shapes, a finite position, and for a cylinder a positive
    finite radius and height and finite tilts, for a plate a positive finite width and height and a
    finite facing (a NaN height or a radius 0 would render nothing, or everything)."""
    first_bad(path, table, ~table["class"].isin(labels.OBJECT_CLASSES).to_numpy(), "class",
               f"an object class {list(labels.OBJECT_CLASSES)}", "element")
    shapes = ("cylinder", *PLATE_SHAPES)
    first_bad(path, table, ~table["shape"].isin(shapes).to_numpy(), "shape", f"one of {list(shapes)}", "element")
    for name in ("x", "y", "z"):
        first_bad(path, table, ~np.isfinite(table[name].to_numpy(np.float64)), name, "a finite value (m)", "element")
    cylinder = (table["shape"] == "cylinder").to_numpy()
    for mask, names in ((cylinder, ["radius", "height"]), (~cylinder, ["width", "height"])):
        for name in names:
            v = table[name].to_numpy(np.float64)
            first_bad(path, table, mask & ~(np.isfinite(v) & (v > 0)), name,
                       f"a finite value > 0 (m) for every {'cylinder' if mask is cylinder else 'plate'}", "element")
    for mask, names in ((cylinder, ["tilt_x", "tilt_y"]), (~cylinder, ["yaw"])):
        for name in names:
            first_bad(path, table, mask & ~np.isfinite(table[name].to_numpy(np.float64)), name, "a finite value",
                       "element")


def _pose_values(table: pd.DataFrame, path) -> None:
    """Estimated poses: unit quaternions and finite stated sigmas > 0."""
    q = table[["qx", "qy", "qz", "qw"]].to_numpy(np.float64)
    norm = np.linalg.norm(q, axis=1)
    table = table.assign(quaternion_norm=norm)
    first_bad(path, table, ~(np.abs(norm - 1.0) <= 1e-6), "quaternion_norm",
               "unit quaternions qx, qy, qz, qw (|q| = 1 within 1e-6)", "frame")
    for name in ("sigma_x", "sigma_y", "sigma_z", "sigma_roll", "sigma_pitch", "sigma_yaw"):
        v = table[name].to_numpy(np.float64)
        first_bad(path, table, ~(np.isfinite(v) & (v > 0)), name, "a finite stated sigma > 0", "frame")


def _columns(spec: dict[str, pa.DataType]) -> tuple[tuple[str, pa.DataType], ...]:
    return tuple(spec.items())


F64, I64, STR = pa.float64(), pa.int64(), pa.string()

DETECTIONS = TableArtifact("detections", _columns({
    "frame": I64, "detection": I64, "class": pa.uint8(), "score": pa.float32(),
    "height": pa.int32(), "width": pa.int32(), "rle": STR,
    "bbox_x": F64, "bbox_y": F64, "bbox_w": F64, "bbox_h": F64,
    "area": I64, "contours": pa.list_(pa.list_(pa.int32()))}),
    doc="""one row per instance mask: frame; detection id, unique within the sequence (0, 1, ... in
frame order); class 1 pole, 2 traffic light, 3 traffic sign; score in [0, 1]; height, width of
the image (px); rle: COCO compressed RLE counts (pycocotools); COCO bbox (px); area (pixels);
contours: outer boundary of each connected part, flat x0, y0, x1, y1, ...""")

POSES = TableArtifact("poses", _columns({
    "frame": I64, "t": F64, "x": F64, "y": F64, "z": F64, "qx": F64, "qy": F64, "qz": F64, "qw": F64,
    "sigma_x": F64, "sigma_y": F64, "sigma_z": F64, "sigma_roll": F64, "sigma_pitch": F64, "sigma_yaw": F64,
    "motion": STR, "icp_fitness": F64}),
    doc="""T_world_vehicle at each frame's trigger time; sigma_x/y/z: marginal 1-sigma of the
position in the world frame (m); sigma_roll/pitch/yaw: of the rotation about the body axes
(rad); motion: how the step from the previous frame was measured (start, lidar, wheel,
constant_velocity); icp_fitness: ICP inlier fraction of that step (NaN unless lidar).""", values=_pose_values)

SPLIT = TableArtifact("split", _columns({
    "sequence": STR, "city": STR, "frame": I64, "t": F64, "x": F64, "y": F64,
    "split": STR, "area": STR, "evaluate": pa.bool_()}),
    doc="""one row per frame of one sequence; x, y: estimated reference position (m); split:
train, test or buffer; area: the test area of a test or buffer frame ("" for train); evaluate:
the test frames that are scored (every n-th).""")

ODOMETRY_STEPS = TableArtifact("odometry_steps", _columns({
    "frame0": I64, "frame1": I64, "x": F64, "y": F64, "z": F64, "qx": F64, "qy": F64, "qz": F64, "qw": F64,
    "source": STR, "fitness": F64, "rmse_m": F64}),
    keys=("sequence", "chunk"),
    doc="""one row per odometry step of one chunk of a sequence (chunk: "i-of-n"): the motion
T_{v(frame0) v(frame1)} between consecutive frames as x, y, z, quaternion; source: lidar, wheel
or constant_velocity; fitness, rmse_m: the ICP's inlier fraction and RMSE (NaN unless lidar).""")

MAP = TableArtifact("map", _columns({
    "element": I64, "class": pa.uint8(), "shape": STR,
    "x": F64, "y": F64, "z": F64, "radius": F64, "height": F64, "width": F64, "yaw": F64,
    "tilt_x": F64, "tilt_y": F64,
    "n_detections": I64, "n_views": I64, "n_visible": I64, "n_points": I64, "n_rays": I64, "rms_points_m": F64,
    "rms_rays_px": F64, "sigma_x": F64, "sigma_y": F64, "sigma_z": F64, "sigma_radius": F64, "sigma_height": F64, "sigma_width": F64,
    "sigma_yaw": F64, **{f"cost_{shape}": F64 for shape in PLATE_SHAPES},
    "facing": STR, "detections": pa.list_(I64)}),
    doc="""one row per element (world frame, m, rad; NaN where a shape has no such parameter):
cylinders (poles, traffic lights): x, y, z = axis foot, radius, height (foot to top), tilt_x/y
(m per m); plates (signs): x, y, z = centre, yaw = facing normal, width, height. Statistics:
detections, distinct frames (views), frames whose camera could see it unoccluded (visible: the
n of the look-alike test, xdmap.mapping.lookalike), points and outline rays used; RMS of the point residuals
(m) and of the ray residuals (px); 1-sigma of the parameters; cost_<shape>: the robust cost of
each plate shape (the least wins); facing: what decided a sign's facing (post, post_points,
cameras; "" for cylinders); detections: the ids of its detections.""", values=_map_values)

REJECTED = TableArtifact("map_rejected", _columns({
    "candidate": I64, "class": pa.uint8(), "n_detections": I64, "n_views": I64, "n_visible": I64, "n_points": I64,
    "x": F64, "y": F64, "z": F64, "reason": STR, "detections": pa.list_(I64)}),
    doc="""candidates left out of the map, with the median of their points, the reason and their
detections; n_visible: the frames that could see it, for a candidate rejected by the look-alike
test (-1: rejected before it)""")

CITY_MAP = TableArtifact("city_map", MAP.columns + (("sequence", STR), ("object", I64)), keys=("city",),
                         doc="""the map of a city (mapping.scope: city, xdmap.mapping.city): every element of
every sequence's own map, in that sequence's frame, with its sequence and the city's object it is a
copy of (copies of one object in several sequences share it). A sequence's map.parquet is its view
(xdmap.mapping.city.sequence_view).""", values=_map_values)

CITY_REJECTED = TableArtifact("city_map_rejected", (("sequence", STR),) + REJECTED.columns, keys=("city",),
                              doc="every sequence's rejected candidates, as map_rejected, with their sequence")

MAP_COUNTS = TableArtifact("map_quality_counts", _columns({
    "sequence": STR, "class": STR, "frame": STR, "truth": I64, "elements": I64, "matched": I64, "matched_any": I64}),
    doc="per class and frame (local, global): truth instances considered, elements near the route, matched")

MAP_ERRORS = TableArtifact("map_quality_errors", _columns({
    "sequence": STR, "frame": STR, "element": I64, "truth_instance": I64, "class": I64, "position_m": F64,
    "radius_m": F64, "height_m": F64, "width_m": F64, "plate_height_m": F64, "facing_deg": F64, "shape_ok": F64,
    "shape": STR, "truth_shape": STR}),
    doc="per matched element and frame (local, global): its parameter errors against the truth")

REPROJECTION = TableArtifact("reprojection", _columns({
    "sequence": STR, "frame": I64, "truth_instance": I64, "element": I64, "pixels": I64,
    "iou_map": F64, "iou_detector": F64}),
    doc="per scored frame and visible true instance: IoU of the map's mask and of the detector's")

LABEL_DISTANCE = TableArtifact("label_distance", _columns({
    "variant": STR, "sequence": STR, "kind": STR, "bin": I64, "bin_m": F64, "ref": I64, "pred": I64, "count": I64}),
    keys=("variant", "sequence"),
    doc="""confusion counts of XD-MAP labels by distance: kind (2d, 2d_undilated, 3d), distance bin
(floor(horizontal distance / bin_m), the last open), reference and predicted class (-1: none)""")

LABEL_LOSSES = TableArtifact("label_losses", _columns({
    "variant": STR, "sequence": STR, "truth_instance": I64, "class": I64, "reason": STR, "pixels": I64,
    "points": I64}),
    keys=("variant", "sequence"),
    doc="""per truth instance and class: truth pixels and points under reason "", and those lost
to each reason of xdmap.render.breakdown.REASONS""")


DRIVE_SUMMARY = RecordArtifact("drive_summary", ("n_frames", "duration_s", "n_points", "n_empty_scans", "length_m",
                                                 "synthetic"))
POSE_QUALITY = RecordArtifact("pose_quality", ("frames", "length_m", "ate_trans_rmse_m", "rpe_pairs",
                                               "rpe_trans_rmse_m", "rpe_rot_rmse_deg"))
SPLIT_CHECK = RecordArtifact("split_check", ("min_distance_m", "cities", "sequences"), keys=())
KITTI360_IMPORT = RecordArtifact("kitti360_import", ("drive", "frames", "first_frame", "last_frame",
                                                     "interpolated_poses", "left_out", "sweep_period_s",
                                                     "gnss_pairs", "gnss_rms_m", "objects", "odometry_median_deg",
                                                     "odometry_median_m", "reflectance_clipped", "image_offset_ms"))

