# Memory at paper size on one machine: one sequence of 542 frames (seq1's route of the default
# town at 11 m/s) from the paper's sensors (128 x 1812 LiDAR at 10 Hz, 4096 x 1536 camera), with
# the paper's label angles and toy-size models, so that each per-sequence rule's peak memory
# (results/benchmarks/*, max_rss) is measured at the paper's frame size in under an hour on
# 2 cores. README: Memory at paper size.
profile: memory
seed: 2026

cities:
  town:
    grid: {nx: 6, ny: 4, block_m: 110, jitter_m: 6, curve_m: 10}
    density_per_km: {pole: 60, sign: 50, tree: 40, bollard: 30, parked_car: 20}
    traffic_lights: {junction_fraction: 0.7, mast_fraction: 0.4}
    moving_cars: 25

sequences:
  mem1: {city: town, route: [[0, 0], [3, 0], [3, 2]], speed_mps: 11}

sensors:
  frame_rate_hz: 10
  lidar: {rows: 128, fov_up_deg: 15, fov_down_deg: -25, columns: 1812, sweep_period_s: 0.1,
          max_range_m: 120, min_range_m: 1.5, range_noise_m: 0.02, dropout: 0.02}
  camera: {width: 4096, height: 1536, hfov_deg: 100, noise_dn: 2}

split:
  test_areas:
    - {name: east, city: town, polygon: [[280, 60], [380, 60], [380, 160], [280, 160]]}
  buffer_m: 100
  eval_every: 5

poses:
  chunks: 2

labels:
  dilate_deg: 0.1987     # 360 / 1812, as config/paper.yaml
  min_area_deg2: 0.12    # 2 x (360 / 1812) x (40 / 128)

# Toy models (config/ci.yaml's): the memory that matters is the data's, at the paper's frame size.
training:
  seeds: 1
  bootstrap_samples: 200
  semantic2d:
    steps: 10
    batch_size: 2
    warmup_steps: 2
    checkpoint_every: 10
    model: &tiny
      embedding_size: 8
      hidden_sizes: [8, 16, 32, 32]
      feature_size: 32
      mask_feature_size: 16
      encoder_layers: 1
      encoder_feedforward_dim: 32
      hidden_dim: 16
      decoder_layers: 1
      num_attention_heads: 2
      dim_feedforward: 32
      num_queries: 8
      train_num_points: 512
  panoptic2d:
    steps: 10
    batch_size: 2
    warmup_steps: 2
    checkpoint_every: 10
    model: *tiny
  semantic3d:
    steps: 10
    batch_size: 1
    warmup_steps: 2
    checkpoint_every: 10
    model:
      grid: [64, 64, 8]
      init_size: 4
      levels: 2
      height_pool_levels: 1
      point_mlp: [16, 32]
      compress: 8
      head_hidden: 16

# The resolution study is not part of this run (`all` runs no study); it must name a sequence here.
studies:
  resolution: {sequence: mem1}
