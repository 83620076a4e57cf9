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
