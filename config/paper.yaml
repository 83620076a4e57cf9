# Paper scale: the sensors of the XD-MAP paper (128 x 1812 LiDAR at 10 Hz, 4096 x 1536
# camera) and sequences of its Table 1 lengths (2.9-5.4 km) in one larger city. Meant for a
# cluster (profiles/slurm); far beyond a 2-core machine.
profile: paper
seed: 2026

cities:
  metro:
    grid: {nx: 10, ny: 8, block_m: 120, jitter_m: 8, curve_m: 12}
    density_per_km: {pole: 80, sign: 55, tree: 40, bollard: 30, parked_car: 20}
    traffic_lights: {junction_fraction: 0.8, mast_fraction: 0.4}
    moving_cars: 150

sequences:
  seq1: {city: metro, route: [[0, 0], [9, 0], [9, 3], [0, 3], [0, 6], [3, 6]], speed_mps: 10}
  seq2: {city: metro, route: [[0, 7], [9, 7], [9, 5], [6, 5]], speed_mps: 10}
  seq3: {city: metro, route: [[1, 1], [1, 7], [3, 7], [3, 1], [5, 1]], speed_mps: 10}
  seq4: {city: metro, route: [[9, 0], [9, 7], [6, 7], [6, 0], [4, 0], [4, 5], [2, 5]], speed_mps: 10}
  seq5: {city: metro, route: [[0, 2], [9, 2], [9, 4], [0, 4], [0, 5]], speed_mps: 10}

sensors:
  frame_rate_hz: 10
  lidar: {rows: 128, fov_up_deg: 15, fov_down_deg: -25, columns: 1812, sweep_period_s: 0.1,
          max_range_m: 120, min_range_m: 1.5, range_noise_m: 0.02, dropout: 0.02}
  camera: {width: 4096, height: 1536, hfov_deg: 100, noise_dn: 2}

split:
  test_areas:
    - {name: north, city: metro, polygon: [[-20, 300], [300, 300], [300, 420], [-20, 420]]}
    - {name: east, city: metro, polygon: [[900, 180], [1140, 180], [1140, 300], [900, 300]]}
  buffer_m: 100
  eval_every: 5

# The simulation in 8 parts (each a job; the drive's bytes do not depend on it).
simulation:
  chunks: 8

# Odometry of a 5,000-frame sequence in 8 parallel chunks (scatter-gather), joined before the fusion.
poses:
  chunks: 8

# A paper-size map has about 1,900 elements: fitted by 8 processes side by side.
mapping:
  threads: 8

# The paper's training settings (for a GPU cluster): Mask2Former Swin-T, AdamW at base lr 1e-4 with
# the backbone at 0.4x, poly schedule, 80k iterations at batch 10 (semantic) and 68k at batch 16
# (panoptic); Cylinder3D at its published size, AdamW lr 1e-3, weight decay 0.01, 12 epochs at batch 16.
# The paper's label rendering: a one-pixel dilation and a two-pixel minimum segment of its
# 128 x 1812 sensor, as the angles the workflow uses at any resolution (README: XD-MAP labels).
labels:
  chunks: 4              # each variant's frames in 4 parts (a baseline: ~1 s a frame here)
  dilate_deg: 0.1987     # 360 / 1812
  min_area_deg2: 0.12    # 2 x (360 / 1812) x (40 / 128)

training:
  device: cuda
  threads: 8
  # Mask2Former's panoptic inference: object_mask_threshold 0.8, overlap_threshold 0.8
  inference: {score_threshold: 0.8, overlap_threshold: 0.8}
  semantic2d:
    steps: 80000
    batch_size: 10
    lr: 1.0e-4
    backbone_multiplier: 0.4
    weight_decay: 0.05
    schedule: poly
    warmup_steps: 0
    checkpoint_every: 2000
    log_every: 100
    runtime_min: 2880
    model: &swin_t
      backbone: swin
      embed_dim: 96
      depths: [2, 2, 6, 2]
      num_heads: [3, 6, 12, 24]
      window_size: 7
      drop_path_rate: 0.3
      feature_size: 256
      mask_feature_size: 256
      encoder_layers: 6
      encoder_feedforward_dim: 1024
      hidden_dim: 256
      decoder_layers: 9
      num_attention_heads: 8
      dim_feedforward: 2048
      num_queries: 100
      train_num_points: 12544
      mask_points: 12544  # each mask's loss on uncertainty points (oversample 3, importance 0.75)
      pixel_ce_weight: 0  # Mask2Former's loss has no per-pixel term
  panoptic2d:
    steps: 68000
    batch_size: 16
    lr: 1.0e-4
    backbone_multiplier: 0.4
    weight_decay: 0.05
    schedule: poly
    warmup_steps: 0
    checkpoint_every: 2000
    log_every: 100
    runtime_min: 2880
    model: *swin_t
  semantic3d:
    epochs: 12
    batch_size: 16
    lr: 1.0e-3
    weight_decay: 0.01
    schedule: constant
    warmup_steps: 0
    checkpoint_every: 500
    log_every: 50
    runtime_min: 2880
    model:
      grid: [480, 360, 32]
      init_size: 32
      point_mlp: [64, 128, 256, 256]
      compress: 16
      levels: 4
