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
  buffer_m: 20
  eval_every: 5
