# A real drive: one KITTI-360 drive imported (rule import_kitti360) in place of a simulated one,
# then detection, poses, the map, its quality against KITTI-360's 3D boxes, Table 1, the pseudo
# labels, their SemanticKITTI / COCO panoptic export and the network inputs. README: Real drives.
#
# Point `root` at your download (the folder holding calibration/, data_2d_raw/, data_3d_raw/,
# data_poses/ and data_3d_bboxes/), and give the camera masks: detector.kind imported reads COCO
# panoptic masks you made for the drive's image_00 (one PNG per frame, named by the KITTI-360
# frame, e.g. 0000000250.png or 000250.png); mask2former runs a local checkpoint instead.
# A real drive has no per-point truth: no label quality, breakdown or label figures, no models.
profile: kitti360
seed: 2026

cities: {}  # no synthetic city: every sequence is imported

sequences:
  k360_00:
    source: kitti360
    city: karlsruhe  # KITTI-360's map frame, which all its drives share
    kitti360: {root: data/KITTI-360, drive: 2013_05_28_drive_0000_sync, columns: 2048}

sensors:
  frame_rate_hz: 10  # KITTI-360's; an imported drive brings its own LiDAR and camera

# Polygons in KITTI-360's map frame (x east, y north, m; the poses.txt frame) keep frames out of
# training; none here: every frame is a training frame. The paper's buffer is 100 m.
split:
  test_areas: []
  buffer_m: 100

detector:
  kind: imported
  imported:
    json: data/masks/{seq}/panoptic.json
    png_dir: data/masks/{seq}/panoptic

poses:
  chunks: 4  # about 1,000 frames each on a long drive (README: Paper scale)

# The HDL-64E's angles: one column of 2048 is 0.1758 deg; two pixels of a 26.9 deg / 64 beam
# column are 2 x 0.1758 x 0.42 = 0.148 square degrees.
labels:
  chunks: 4  # each variant's frames in 4 parallel parts (a long drive's B1 takes about 1 s per frame)
  variants: [xdmap_r50_f10_mc, b1_r50_f10_mc, b2_r50_f10_mc]
  export: [xdmap_r50_f10_mc]
  dilate_deg: 0.1758
  min_area_deg2: 0.148

evaluation:
  breakdown_variants: []  # the breakdown scores against per-point truth

training:
  semantic2d: {variants: []}
  panoptic2d: {variants: []}
  semantic3d: {variants: []}
