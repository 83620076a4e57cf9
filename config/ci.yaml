# CI: a tiny drive through a 3x2 city, small sensors; the whole workflow runs in minutes.
profile: ci
seed: 7

cities:
  tiny:
    grid: {nx: 3, ny: 2, block_m: 70, jitter_m: 3, curve_m: 5}
    density_per_km: {pole: 80, sign: 70, tree: 30, bollard: 20, parked_car: 15}
    moving_cars: 4

sequences:
  ci_a: {city: tiny, route: [[0, 0], [1, 0]], speed_mps: 12}
  ci_b: {city: tiny, route: [[2, 1], [1, 1]], speed_mps: 12}

sensors:
  frame_rate_hz: 10
  lidar: {rows: 16, fov_up_deg: 15, fov_down_deg: -25, columns: 256, max_range_m: 80}
  camera: {width: 192, height: 72, hfov_deg: 100}

split:
  test_areas:
    - {name: corner, city: tiny, polygon: [[120, 40], [170, 40], [170, 100], [120, 100]]}
  buffer_m: 20  # a 3x2 city has no room for the paper's 100 m
  allow_train_near_test: true
  eval_every: 5

# The simulation in two parts and the odometry in two chunks, so that the integration test runs
# the scatter-gathers they have at scale.
simulation:
  chunks: 2

poses:
  chunks: 2

# A ci map has under 20 elements, too few to share between processes (at least 32 each): one
# thread, so that the job does not hold a second core it leaves idle.
mapping:
  threads: 1

# Every model of the paper's tables, at toy sizes: the DAG is the default's, run in minutes.
training:
  seeds: 2
  bootstrap_samples: 200
  diagnostic_frames: 4
  semantic2d:
    steps: 30
    batch_size: 2
    warmup_steps: 3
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
    steps: 30
    batch_size: 2
    crop_columns: 128
    warmup_steps: 3
    checkpoint_every: 10
    model: *tiny
  semantic3d:
    steps: 20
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

# The resolution study at two tiny resolutions (the run's own 16x256 is its baseline).
studies:
  resolution: {sequence: ci_a, lidars: ["16x256", "32x512"], train_steps: 2, scan_timing_every: 5}
  # the learning curves of two 2D semantic variants at half and the full budget
  learning_curves: {tasks: [semantic2d], variants: [xdmap_r50_f10_mc, b1_r50_f10_mc], budgets: [0.5, 1]}
