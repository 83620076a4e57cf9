"""Result files as typed artifacts: each file's schema, its one writer and its one reader.

Every result a rule writes and another reads goes through a writer and a reader named here;
scripts never open a result file by hand. A file records what it is and whose it is (Parquet
schema metadata, an ``_artifact`` entry in NPZ, an ``artifact`` field in JSON): ``{"artifact":
kind, "sequence": ..., ...}``. Readers check the kind, the identity asked for, every column or
array with its type, and raise ArtifactError naming the file, the field, what was expected and
what was found. Aggregating rules pair their inputs by that recorded identity
(:func:`by_sequence`), never by position.

This package is a leaf: the machinery (``core``: tables and records; ``frames``: per-frame NPZ
archives) and the schemas (``schemas``), importing only io, labels and geometry.primitives. The
containers with behaviour live with their concept and use the machinery: the poses in
xdmap.poses.table, the labels in xdmap.render.labelset, the network inputs in
xdmap.render.inputs, the label quality in xdmap.render.quality, the city on xdmap.sim.city.City.

| file (under results/)                 | writer                     | reader                     |
|---------------------------------------|----------------------------|----------------------------|
| config.yaml                           | config.save_config         | (people; config.load_config) |
| cities/{city}/                        | sim.city.City.save         | sim.city.City.load         |
| {seq}/import.json (imported drives)   | KITTI360_IMPORT.save       | KITTI360_IMPORT.load       |
| {seq}/drive_summary.json              | DRIVE_SUMMARY.save         | DRIVE_SUMMARY.load         |
| {seq}/detections.parquet              | DETECTIONS.save            | DETECTIONS.load            |
| {seq}/poses.parquet                   | POSES.save                 | poses.table.load_poses     |
| {seq}/pose_quality.json               | POSE_QUALITY.save          | POSE_QUALITY.load          |
| {seq}/split.parquet                   | SPLIT.save                 | SPLIT.load                 |
| split_check.json                      | SPLIT_CHECK.save           | SPLIT_CHECK.load           |
| {seq}/odometry/{i}-of-{n}.parquet     | ODOMETRY_STEPS.save        | load_tables(..., key="chunk") |
| {seq}/map.parquet                     | MAP.save                   | MAP.load                   |
| {seq}/map_rejected.parquet            | REJECTED.save              | REJECTED.load              |
| maps/{city}/map.parquet, map_rejected.parquet (mapping.scope: city) | CITY_MAP.save, CITY_REJECTED.save | CITY_MAP.load, CITY_REJECTED.load |
| {seq}/map_quality_{counts,errors}.parquet | MAP_COUNTS.save, MAP_ERRORS.save | MAP_COUNTS.load, MAP_ERRORS.load |
| {seq}/reprojection.parquet            | REPROJECTION.save          | REPROJECTION.load          |
| labels/{variant}/{seq}/labels.npz     | render.labelset.write_labels (save_labels) | render.labelset.load_labels |
| labels/{variant}/{seq}/quality.json   | render.quality.save_label_quality | render.quality.load_label_quality |
| labels/{variant}/{seq}/breakdown_{distance,losses}.parquet | LABEL_DISTANCE.save, LABEL_LOSSES.save | LABEL_DISTANCE.load, LABEL_LOSSES.load |
| inputs/{mc}/{seq}/inputs.npz          | render.inputs.write_inputs (save_inputs) | render.inputs.load_inputs |
| models/{task}/{variant}/seed{k}/model.pt | learn.checkpoint.save_model | learn.checkpoint.read_model (learn.models.load) |
| models/{task}/{variant}/seed{k}/loss.csv | learn.checkpoint.save_loss_curve | (people, pandas)   |
| metrics/{task}/{variant}.json         | learn.checkpoint.save_model_metrics | learn.checkpoint.load_model_metrics |
| tables/*.csv, *.md, *.tex             | tables.save_table, tables.save_table_tex | (people, pandas) |

End products in the formats of other tools have their writers beside the format:
``{seq}/map.ply`` (xdmap.mapping.export.save_ply), ``exports/{variant}/{seq}/``
(xdmap.render.export.export_labels; read back by xdmap.formats), ``predictions/{task}/{variant}/``
(xdmap.learn.predictions; COCO panoptic and SemanticKITTI, read back by xdmap.formats),
``figures/*.png`` (xdmap.plotting.save).
"""

from xdmap.artifacts.core import (ArtifactError, RecordArtifact, TableArtifact, by_sequence, check_keys,
                                  load_records, load_tables, regular_file)
from xdmap.artifacts.frames import FrameStack
from xdmap.artifacts.schemas import (CITY_MAP, CITY_REJECTED, DETECTIONS, DRIVE_SUMMARY, KITTI360_IMPORT,
                                     LABEL_DISTANCE, LABEL_LOSSES, MAP, MAP_COUNTS, MAP_ERRORS, ODOMETRY_STEPS,
                                     POSE_QUALITY, POSES, REJECTED, REPROJECTION, SPLIT, SPLIT_CHECK)

__all__ = ["ArtifactError", "RecordArtifact", "TableArtifact", "by_sequence", "check_keys", "load_records",
           "load_tables", "regular_file", "FrameStack", "CITY_MAP", "CITY_REJECTED", "DETECTIONS", "DRIVE_SUMMARY",
           "KITTI360_IMPORT", "LABEL_DISTANCE", "LABEL_LOSSES", "MAP", "MAP_COUNTS", "MAP_ERRORS", "ODOMETRY_STEPS",
           "POSE_QUALITY", "POSES", "REJECTED", "REPROJECTION", "SPLIT", "SPLIT_CHECK"]
