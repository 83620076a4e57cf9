# Default: the built-in synthetic city, sized so that `snakemake --cores 2` reproduces every
# table on a 2-core CPU machine. Six sequences at about a tenth of the paper's lengths; two
# test areas, as in the paper (east on seq1 and seq5, west on seq2 and seq4): every 2nd test
# frame evaluated, 221 frames, and seq3 and seq6 drive the far east of the city, wholly or
# mostly training. Lights at every junction and at signalised crossings: 129 in the city.
# Every key and its meaning: workflow/schemas/config.schema.yaml (README: Config reference).
profile: default
seed: 2026

cities:
  town:
    grid: {nx: 6, ny: 4, block_m: 110, jitter_m: 6, curve_m: 10}
    road: {lane_width_m: 3.5, parking_lane_m: 2.5, sidewalk_m: 4.0, curb_height_m: 0.12}
    density_per_km: {pole: 60, sign: 50, tree: 40, bollard: 30, parked_car: 20}
    traffic_lights: {junction_fraction: 1.0, mast_fraction: 0.4, crossings_per_km: 8}
    sign_away_fraction: 0.15
    buildings: {setback_m: 3, height_m: [6, 20]}
    moving_cars: 25

sequences:
  seq1: {city: town, route: [[0, 0], [3, 0], [3, 2]], speed_mps: 10}
  seq2: {city: town, route: [[0, 3], [2, 3], [2, 2]], speed_mps: 9}
  seq3: {city: town, route: [[3, 3], [5, 3], [5, 1]], speed_mps: 9}
  seq4: {city: town, route: [[4, 3], [1, 3], [1, 2]], speed_mps: 11}
  seq5: {city: town, route: [[0, 3], [0, 1], [3, 1]], speed_mps: 10}
  seq6: {city: town, route: [[5, 0], [5, 2], [3, 2], [3, 3], [2, 3]], speed_mps: 10}

sensors:
  frame_rate_hz: 10
  lidar: {rows: 32, fov_up_deg: 15, fov_down_deg: -25, columns: 1024, sweep_period_s: 0.1,
          max_range_m: 100, min_range_m: 1.5, range_noise_m: 0.02, dropout: 0.02}
  camera: {width: 960, height: 360, hfov_deg: 100, noise_dn: 2}
  rig: {lidar_xyz_m: [1.0, 0.0, 1.9], camera_xyz_m: [1.7, 0.2, 1.5], camera_pitch_deg: 0}
  gnss: {rate_hz: 10, sigma_xy_m: 0.3, sigma_z_m: 0.5, bias_sigma_m: 0.5, bias_tau_s: 60}
  odometry: {rate_hz: 100, sigma_trans_m: 0.002, sigma_rot_rad: 0.0002, scale_error: 0.01, yaw_rate_bias_dps: 0.05}

split:
  test_areas:
    - {name: east, city: town, polygon: [[280, 60], [380, 60], [380, 160], [280, 160]]}
    - {name: west, city: town, polygon: [[40, 270], [165, 270], [165, 390], [40, 390]]}
  buffer_m: 100
  eval_every: 2

# Training recipe (every other key: the schema's defaults, sized for 2 CPU cores). Panoptic:
# crops of 256 columns, mask cells one column wide (column_scale 4), predicted tile by tile at
# the crop width, 1,200 steps: about the CPU time of 300 whole-frame steps at 64 queries, which
# formed no mask (PQ_th 0); measured on seq3's held-out training frames (README, Models).
training:
  panoptic2d:
    crop_columns: 256
    steps: 1200
    warmup_steps: 120
    model: {num_queries: 16, column_scale: 4, tile_columns: 256}
