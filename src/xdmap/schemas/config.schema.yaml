$schema: "https://json-schema.org/draft/2020-12/schema"
title: XD-MAP workflow configuration
description: >
  The science of a run: the synthetic cities, the sequences driven through them, the
  sensors, the split, the map, the labels and their evaluation. Executors and resources
  belong in a profile (profiles/), not here. Every section rejects unknown keys.
type: object
additionalProperties: false
required: [seed, cities, sequences, sensors, split]
properties:
  profile:
    type: string
    description: Name of this configuration (default, ci, paper); recorded with the results.
    default: default
    pattern: "^[a-z][a-z0-9_]*$"
  seed:
    type: integer
    description: Master seed; every random stream (city, drive, sensor noise) is derived from it.
    minimum: 0
    default: 0
  cities:
    type: object
    description: Synthetic cities by id; each is one shared metric world frame (none where every sequence is imported).
    propertyNames: {pattern: "^[a-z][a-z0-9_]*$"}
    additionalProperties: {$ref: "#/$defs/city"}
  sequences:
    type: object
    description: Sequences by id; each is one drive, simulated through a city or imported.
    minProperties: 1
    propertyNames: {pattern: "^[a-z][a-z0-9_]*$"}
    additionalProperties: {$ref: "#/$defs/sequence"}
  sensors: {$ref: "#/$defs/sensors"}
  split: {$ref: "#/$defs/split"}
  detector: {$ref: "#/$defs/detector", default: {}}
  simulation: {$ref: "#/$defs/simulation", default: {}}
  poses: {$ref: "#/$defs/poses", default: {}}
  mapping: {$ref: "#/$defs/mapping", default: {}}
  evaluation: {$ref: "#/$defs/evaluation", default: {}}
  labels: {$ref: "#/$defs/labels", default: {}}
  training: {$ref: "#/$defs/training", default: {}}
  studies: {$ref: "#/$defs/studies", default: {}}
  browser: {$ref: "#/$defs/browser", default: {}}

$defs:
  range2:
    type: array
    description: "[min, max] of a uniform draw."
    items: {type: number, minimum: 0}
    minItems: 2
    maxItems: 2
  xy:
    type: array
    items: {type: number}
    minItems: 2
    maxItems: 2
  xyz:
    type: array
    items: {type: number}
    minItems: 3
    maxItems: 3
  city:
    type: object
    additionalProperties: false
    description: A city on a perturbed grid of junctions joined by curved roads.
    properties:
      grid:
        type: object
        additionalProperties: false
        description: Junction grid.
        default: {}
        properties:
          nx: {type: integer, minimum: 2, maximum: 50, default: 5, description: Junctions along x.}
          ny: {type: integer, minimum: 2, maximum: 50, default: 4, description: Junctions along y.}
          block_m: {type: number, minimum: 40, maximum: 500, default: 110, description: Junction spacing (m).}
          jitter_m: {type: number, minimum: 0, maximum: 30, default: 6, description: Random offset of each junction (m).}
          curve_m: {type: number, minimum: 0, maximum: 40, default: 10, description: Largest sideways bulge of a road between junctions (m).}
      road:
        type: object
        additionalProperties: false
        description: Road cross-section.
        default: {}
        properties:
          lane_width_m: {type: number, minimum: 2.5, maximum: 5, default: 3.5, description: Width of a driving lane (m); one per direction.}
          parking_lane_m: {type: number, minimum: 0, maximum: 4, default: 2.5, description: Width of the parking strip on each side (m).}
          sidewalk_m: {type: number, minimum: 1, maximum: 10, default: 4.0, description: Sidewalk width (m); poles, signs and trees stand on it.}
          curb_height_m: {type: number, minimum: 0, maximum: 0.4, default: 0.12, description: Height of the sidewalk above the road (m).}
      density_per_km:
        type: object
        additionalProperties: false
        description: Objects per km of road, both sides together.
        default: {}
        properties:
          pole: {type: number, minimum: 0, maximum: 500, default: 60, description: Free-standing poles.}
          sign: {type: number, minimum: 0, maximum: 500, default: 50, description: Signs on posts (each post is a pole).}
          tree: {type: number, minimum: 0, maximum: 500, default: 40, description: Trees (trunks look like poles).}
          bollard: {type: number, minimum: 0, maximum: 500, default: 30, description: Bollards (short posts, not poles).}
          parked_car: {type: number, minimum: 0, maximum: 200, default: 20, description: Parked cars in the parking strips.}
      traffic_lights:
        type: object
        additionalProperties: false
        description: Traffic lights at junctions, one per approach.
        default: {}
        properties:
          junction_fraction: {type: number, minimum: 0, maximum: 1, default: 0.7, description: Share of junctions (degree >= 3) with traffic lights.}
          mast_fraction: {type: number, minimum: 0, maximum: 1, default: 0.4, description: Share of lights hung from a mast arm over the road instead of mounted on a pole.}
          crossings_per_km: {type: number, minimum: 0, maximum: 100, default: 0, description: "Signalised pedestrian crossings per km of road, between the junctions; each has a light for either direction of traffic."}
      sign_away_fraction: {type: number, minimum: 0, maximum: 1, default: 0.15, description: Share of signs facing away from the approaching traffic.}
      buildings:
        type: object
        additionalProperties: false
        description: Facades lining the blocks.
        default: {}
        properties:
          setback_m: {type: number, minimum: 0, maximum: 50, default: 3, description: Gap between the sidewalk and the facades (m).}
          height_m: {$ref: "#/$defs/range2", default: [6, 20], description: Facade height range (m).}
      moving_cars: {type: integer, minimum: 0, maximum: 1000, default: 25, description: Cars driving through the city on the opposite lanes.}
  sequence:
    type: object
    additionalProperties: false
    required: [city]
    description: "One drive: simulated along the shortest road path through the given junctions of a synthetic city (source simulated), or imported from a KITTI-360 download (source kitti360)."
    properties:
      source: {type: string, enum: [simulated, kitti360], default: simulated, description: "Where the raw drive comes from: simulated (rule simulate_drive, in a city of `cities`) or kitti360 (rule import_kitti360, from `kitti360`)."}
      city: {type: string, pattern: "^[a-z][a-z0-9_]*$", description: "Simulated: id of the city in `cities`. kitti360: a name for the real world frame its drives share (KITTI-360's map frame; not a key of `cities`), which test areas name."}
      kitti360:
        type: object
        additionalProperties: false
        required: [root, drive]
        description: "The KITTI-360 drive a kitti360 sequence imports (README: Real drives)."
        properties:
          root: {type: string, minLength: 1, description: "The KITTI-360 folder, holding calibration/, data_2d_raw/, data_3d_raw/, data_poses/ (and data_poses_oxts/, data_3d_bboxes/); relative to the working directory."}
          drive: {type: string, pattern: "^[0-9]{4}_[0-9]{2}_[0-9]{2}_drive_[0-9]{4}_sync$", description: "The drive, e.g. 2013_05_28_drive_0000_sync."}
          first: {type: ["integer", "null"], minimum: 0, default: null, description: "First KITTI-360 frame index imported (inclusive); null: the first scan."}
          last: {type: ["integer", "null"], minimum: 0, default: null, description: "Last KITTI-360 frame index imported (inclusive); null: the last scan."}
          columns: {type: integer, minimum: 64, maximum: 8192, default: 2048, description: "Firing columns per turn the scans are binned into (the range image's width)."}
      route:
        type: array
        description: "Simulated only: junctions [i, j] (grid indices) to pass in order; consecutive ones are joined by the shortest road path."
        minItems: 2
        items:
          type: array
          items: {type: integer, minimum: 0}
          minItems: 2
          maxItems: 2
      speed_mps: {type: number, exclusiveMinimum: 0, maximum: 40, default: 10, description: "Simulated only: cruise speed (m/s); slower in turns."}
  sensors:
    type: object
    additionalProperties: false
    description: The sensor rig shared by all sequences of a run.
    properties:
      frame_rate_hz: {type: number, exclusiveMinimum: 0, maximum: 50, default: 10, description: Frame (trigger) rate; the LiDAR sweeps once per frame.}
      lidar:
        type: object
        additionalProperties: false
        default: {}
        description: 360 degree rolling-shutter LiDAR; each column is measured at its own time and pose.
        properties:
          rows: {type: integer, minimum: 2, maximum: 256, default: 32, description: Beams, evenly spread over the vertical FOV (unless elevations_deg is given).}
          fov_up_deg: {type: number, minimum: -90, maximum: 90, default: 15, description: Top of the vertical FOV (deg).}
          fov_down_deg: {type: number, minimum: -90, maximum: 90, default: -25, description: Bottom of the vertical FOV (deg).}
          elevations_deg:
            type: [array, "null"]
            items: {type: number, minimum: -90, maximum: 90}
            minItems: 2
            default: null
            description: Explicit beam elevations (deg), strictly decreasing; overrides rows/fov.
          columns: {type: integer, minimum: 16, maximum: 8192, default: 1024, description: Firings per turn (horizontal resolution 360/columns deg).}
          sweep_period_s: {type: number, exclusiveMinimum: 0, maximum: 1, default: 0.1, description: Duration of one turn (s).}
          max_range_m: {type: number, exclusiveMinimum: 0, maximum: 500, default: 100, description: Farthest return (m).}
          min_range_m: {type: number, minimum: 0, maximum: 10, default: 1.5, description: Nearest return (m); closer hits (the own car) are dropped.}
          range_noise_m: {type: number, minimum: 0, maximum: 1, default: 0.02, description: 1-sigma Gaussian range noise (m).}
          dropout: {type: number, minimum: 0, maximum: 1, default: 0.02, description: Probability that a return is lost.}
      camera:
        type: object
        additionalProperties: false
        default: {}
        description: Front pinhole camera, global shutter at the trigger time.
        properties:
          width: {type: integer, minimum: 16, maximum: 8192, default: 960, description: Image width (px).}
          height: {type: integer, minimum: 8, maximum: 8192, default: 360, description: Image height (px).}
          hfov_deg: {type: number, exclusiveMinimum: 10, exclusiveMaximum: 170, default: 100, description: Horizontal field of view (deg).}
          noise_dn: {type: number, minimum: 0, maximum: 50, default: 2, description: 1-sigma pixel noise (8-bit digital numbers).}
      rig:
        type: object
        additionalProperties: false
        default: {}
        description: Mounting in the vehicle frame (x forward, y left, z up; origin on the road below the rear axle).
        properties:
          lidar_xyz_m: {$ref: "#/$defs/xyz", default: [1.0, 0.0, 1.9], description: LiDAR centre (m).}
          camera_xyz_m: {$ref: "#/$defs/xyz", default: [1.7, 0.2, 1.5], description: Camera centre (m); its offset from the LiDAR is the parallax.}
          camera_pitch_deg: {type: number, minimum: -30, maximum: 30, default: 0, description: Camera pitch, positive looking down (deg).}
      gnss:
        type: object
        additionalProperties: false
        default: {}
        description: Position fixes with white noise and a slowly wandering bias (first-order Gauss-Markov).
        properties:
          rate_hz: {type: number, exclusiveMinimum: 0, maximum: 100, default: 10, description: Fix rate.}
          sigma_xy_m: {type: number, exclusiveMinimum: 0, maximum: 20, default: 0.3, description: 1-sigma horizontal white noise (m), also the stated sigma.}
          sigma_z_m: {type: number, exclusiveMinimum: 0, maximum: 20, default: 0.5, description: 1-sigma vertical white noise (m), also the stated sigma.}
          bias_sigma_m: {type: number, minimum: 0, maximum: 20, default: 0.5, description: Stationary 1-sigma of the bias per axis (m); not part of the stated sigma.}
          bias_tau_s: {type: number, exclusiveMinimum: 0, maximum: 100000, default: 60, description: Correlation time of the bias (s).}
      odometry:
        type: object
        additionalProperties: false
        default: {}
        description: Relative motion from wheels and IMU, with scale error and yaw-rate bias (drift).
        properties:
          rate_hz: {type: number, exclusiveMinimum: 0, maximum: 1000, default: 100, description: Increment rate.}
          sigma_trans_m: {type: number, exclusiveMinimum: 0, maximum: 1, default: 0.002, description: 1-sigma translation noise per increment (m), stated.}
          sigma_rot_rad: {type: number, exclusiveMinimum: 0, maximum: 1, default: 0.0002, description: 1-sigma yaw noise per increment (rad), stated.}
          scale_error: {type: number, minimum: -0.2, maximum: 0.2, default: 0.01, description: Relative error of the travelled distance (wheel radius).}
          yaw_rate_bias_dps: {type: number, minimum: -10, maximum: 10, default: 0.05, description: Gyro bias (deg/s).}
  split:
    type: object
    additionalProperties: false
    required: [test_areas]
    description: Geographic split (architecture section 6).
    properties:
      test_areas:
        type: array
        description: "Test areas, polygons in the world frame of a city (or of imported drives); none: every frame trains, and no model can be evaluated."
        items:
          type: object
          additionalProperties: false
          required: [name, city, polygon]
          properties:
            name: {type: string, pattern: "^[a-z][a-z0-9_]*$", description: Id of the area.}
            city: {type: string, pattern: "^[a-z][a-z0-9_]*$", description: City whose world frame the polygon is in.}
            polygon:
              type: array
              description: "Vertices [x, y] (m), at least 3."
              minItems: 3
              items: {$ref: "#/$defs/xy"}
      buffer_m: {type: number, minimum: 0, maximum: 10000, default: 100, description: Frames closer than this to a test area (but outside) are buffer, unused.}
      eval_every: {type: integer, minimum: 1, maximum: 1000, default: 5, description: Evaluate every n-th test frame.}
      allow_train_near_test: {type: boolean, default: false, description: "Accept a buffer_m below the paper's 100 m. It gives up distance: train frames then see a test area's objects from close by, and test scores can be inflated (the split table reports the measured gap and the object leak)."}
      object_leak: {type: string, enum: [report, refuse], default: report, description: "Objects labelled in a training frame and in an evaluated test frame (within tau of both; split table): report them (the paper's protocol, whose 100 m buffer is shorter than 2 tau), or refuse the split."}
      object_match_m: {type: number, exclusiveMinimum: 0, maximum: 10, default: 1.0, description: "Map elements of one class whose centres lie this close (m, horizontally) are one object across sequences, for the object leak."}
  class_map:
    type: object
    description: "Detector label name -> our class (pole, traffic_light, traffic_sign); names compare without case, spaces or punctuation."
    additionalProperties: {type: string, enum: [pole, traffic_light, traffic_sign]}
  detector:
    type: object
    additionalProperties: false
    default: {}
    description: The camera instance detector (architecture section 4) writing results/{seq}/detections.parquet.
    properties:
      kind: {type: string, enum: [simulated, mask2former, imported], default: simulated, description: "Which detector: simulated (synthetic drives; truth ids plus an error model), mask2former (a local transformers checkpoint) or imported (COCO panoptic PNG + JSON)."}
      simulated:
        type: object
        additionalProperties: false
        default: {}
        description: Error model of the simulated network.
        properties:
          miss_rate: {type: number, minimum: 0, maximum: 1, default: 0.03, description: Share of large objects missed.}
          half_area_px: {type: number, minimum: 0, default: 30, description: "Visible area (px) at which half of the objects are missed; misses grow as objects get small."}
          border_px: {type: integer, minimum: 0, maximum: 100, default: 3, description: Pixels lost at the image border by objects touching it.}
          border_miss_rate: {type: number, minimum: 0, maximum: 1, default: 0.3, description: Share of objects touching the border that are missed.}
          boundary_px: {type: number, minimum: 0, maximum: 20, default: 0.7, description: 1-sigma of the mask boundary noise (px).}
          confusion_rate: {type: number, minimum: 0, maximum: 1, default: 0.02, description: Share of detections given another of the three classes.}
          false_positive_rate: {type: number, minimum: 0, maximum: 1, default: 0.05, description: Share of visible look-alikes (tree trunks, bollards) detected as poles.}
          min_area_px: {type: integer, minimum: 1, default: 4, description: Masks smaller than this after the noise are dropped.}
      mask2former:
        type: object
        additionalProperties: false
        default: {}
        description: Mask2Former (transformers) from a local checkpoint directory; nothing is downloaded.
        properties:
          checkpoint: {type: ["string", "null"], default: null, description: "Directory written by save_pretrained (config.json, weights, preprocessor_config.json)."}
          device: {type: string, pattern: "^(cpu|cuda(:[0-9]+)?)$", default: cpu, description: "cpu or cuda[:n]."}
          score_threshold: {type: number, minimum: 0, maximum: 1, default: 0.5, description: Minimum instance score.}
          mask_threshold: {type: number, minimum: 0, maximum: 1, default: 0.5, description: Mask probability threshold.}
          class_map: {anyOf: [{$ref: "#/$defs/class_map"}, {type: "null"}], type: ["object", "null"], default: null, description: "Checkpoint label -> our class; null: the Mapillary Vistas names (pole, utility pole, traffic light, traffic sign front/back)."}
      imported:
        type: object
        additionalProperties: false
        default: {}
        description: Precomputed masks in COCO panoptic format.
        properties:
          json: {type: ["string", "null"], default: null, description: "COCO panoptic JSON per sequence; {seq} is replaced by the sequence id."}
          png_dir: {type: ["string", "null"], default: null, description: "Folder of its PNGs; {seq} is replaced by the sequence id."}
          class_map: {$ref: "#/$defs/class_map", default: {pole: pole, traffic light: traffic_light, traffic sign: traffic_sign}, description: Category name -> our class.}
  simulation:
    type: object
    additionalProperties: false
    default: {}
    description: How the simulation of a sequence is split into jobs (the drive's bytes are the same for any split).
    properties:
      chunks:
        type: integer
        minimum: 1
        maximum: 1000
        default: 1
        description: "A simulated sequence's frames are simulated in this many even parts, parallel jobs (rule simulate_frames, Snakemake scatter-gather), assembled into the drive by simulate_drive."
  poses:
    type: object
    additionalProperties: false
    default: {}
    description: Pose estimation (LiDAR odometry + GNSS in a GTSAM graph) writing results/{seq}/poses.parquet.
    properties:
      chunks:
        type: integer
        minimum: 1
        maximum: 1000
        default: 1
        description: "Odometry of a sequence runs in this many chunks, parallel jobs (Snakemake scatter-gather), joined before the GNSS fusion; each measures an even share of the steps."
      chunk_overlap_frames:
        type: integer
        minimum: 0
        maximum: 1000
        default: 20
        description: "Frames a chunk registers before its first step, to fill its local map as an unchunked run would (poses.icp.local_map_scans); their steps are not kept. With 10, the ci drive ci_a's 3-chunk rotation RPE was 16% worse than one chunk's."
      icp:
        type: object
        additionalProperties: false
        default: {}
        description: "LiDAR odometry (xdmap.poses.lidar_odometry): each scan's voxel means (points and firing times, 1/32-sweep time bins), deskewed, registered by a point-to-plane ICP (xdmap.poses.icp) into a local map of recent scans' voxel sums in the odometry frame."
        properties:
          voxel_m: {type: number, exclusiveMinimum: 0, maximum: 5, default: 0.25, description: "Voxel size of the scans' means and of the local map (m); the map's int64 voxel keys reach +-2^20 voxels (262 km at 0.25 m) from a chunk's first frame."}
          max_correspondence_m: {type: number, exclusiveMinimum: 0, maximum: 10, default: 1.0, description: Largest point-to-map distance of a correspondence (m).}
          normal_radius_m: {type: number, exclusiveMinimum: 0, maximum: 10, default: 1.2, description: "A map voxel's normal is fitted to its 20 nearest voxel means within this radius (m); zero (no constraint) with fewer than 3."}
          normal_refit_scans: {type: integer, minimum: 1, maximum: 100, default: 10, description: "A map voxel's normal is fitted when the voxel appears and refitted every this many scans while scans touch it, so that a frame fits the new voxels and a share of those it sees again, not the whole map."}
          max_iterations: {type: integer, minimum: 1, maximum: 1000, default: 30, description: ICP iterations per registration at most.}
          converged_m: {type: number, minimum: 0, maximum: 1, default: 0.0005, description: "ICP stops once an update moves the scan's centroid less than this (m) and turns it less than converged_deg."}
          converged_deg: {type: number, minimum: 0, maximum: 1, default: 0.005, description: "ICP stops once an update turns the scan less than this (deg) and moves it less than converged_m."}
          robust_kernel_m: {type: number, exclusiveMinimum: 0, maximum: 5, default: 0.2, description: Scale of the Tukey loss (m).}
          deskew: {type: string, enum: [joint, rounds], default: joint, description: "joint: the scan is deskewed again with each ICP iteration's motion, one registration a frame (22 % less CPU on the default drives, the same RPE). rounds: deskew_iterations registrations, each deskewed with the last one's motion (more robust to violent yaw: a 0.42 m pivot turn at 135 deg/s cost joint 0.3 cm of RPE)."}
          deskew_iterations: {type: integer, minimum: 1, maximum: 10, default: 2, description: "deskew: rounds: deskew-and-register rounds per scan, each with the refined motion."}
          local_map_scans: {type: integer, minimum: 1, maximum: 100, default: 10, description: Recent scans in the local map.}
          min_points: {type: integer, minimum: 3, default: 200, description: Scans with fewer points are not registered; the wheel odometry bridges them.}
          min_fitness: {type: number, minimum: 0, maximum: 1, default: 0.5, description: ICP inlier fraction below which a registration is rejected (wheel odometry instead).}
      fusion:
        type: object
        additionalProperties: false
        default: {}
        description: Batch factor graph (GTSAM, Levenberg-Marquardt) of odometry and GNSS.
        properties:
          lidar_sigma_trans_m: {type: number, exclusiveMinimum: 0, default: 0.005, description: 1-sigma per axis of a LiDAR odometry step's translation (m).}
          lidar_sigma_rot_deg: {type: number, exclusiveMinimum: 0, default: 0.01, description: 1-sigma per axis of a LiDAR odometry step's rotation (deg).}
          fallback_sigma_trans_m: {type: number, exclusiveMinimum: 0, default: 0.5, description: 1-sigma of a step guessed at constant velocity (no scan, no wheel odometry) (m).}
          fallback_sigma_rot_deg: {type: number, exclusiveMinimum: 0, default: 2.0, description: The same for its rotation (deg).}
          gnss_huber_k: {type: number, exclusiveMinimum: 0, default: 1.345, description: Huber threshold of the GNSS factors, in stated sigmas.}
          gnss_bias_sigma_m: {type: number, minimum: 0, default: 0.5, description: "Stationary 1-sigma of the receiver's slowly wandering bias per axis (m), modelled as a Gauss-Markov state; 0: no bias states."}
          gnss_bias_tau_s: {type: number, exclusiveMinimum: 0, default: 60, description: Correlation time of that bias (s).}
          level_sigma_deg: {type: number, exclusiveMinimum: 0, default: 0.2, description: "1-sigma of the roll/pitch prior around level (the attitude reference); with positions alone roll about a straight road is unobservable. Raise it for hilly drives."}
          gnss_max_offset_s: {type: number, exclusiveMinimum: 0, default: 0.5, description: A fix farther than this in time from every frame is not used (s).}
          max_iterations: {type: integer, minimum: 1, default: 100, description: Levenberg-Marquardt iterations.}
  mapping:
    type: object
    additionalProperties: false
    default: {}
    description: The semantic parametric map (results/{seq}/map.parquet), one primitive per object.
    properties:
      scope: {type: string, enum: [city, sequence], default: city, description: "city: one map per city (results/maps/{city}/map.parquet), the maps of every sequence that drives through it fused by object; each sequence's map.parquet is its view (its own elements, and the objects only others mapped, moved into its frame); an edit to one sequence refits its city's map and relabels every sequence of the city. sequence: a map per sequence from its own detections alone."}
      allow_empty: {type: boolean, default: false, description: "Accept a map without any element (a city map in scope city, a sequence map in scope sequence): its XD-MAP labels are then background everywhere, and the jobs log it. Without it such a map stops the run, naming the map and this key, since every XD-MAP label set would be empty."}
      city:
        type: object
        additionalProperties: false
        default: {}
        description: "The fusion of a city's sequence maps (scope city; xdmap.mapping.city)."
        properties:
          fuse_m: {type: number, exclusiveMinimum: 0, default: 1.0, description: "Elements of one class from two sequences closer than this (cylinders by axis x, y; plates by centre) are copies of one object (m)."}
          offset_radius_m: {type: number, exclusiveMinimum: 0, default: 100.0, description: "The offset between two sequences' frames near a borrowed object is the median over their shared objects within this radius (m)."}
          offset_neighbours: {type: integer, minimum: 1, default: 5, description: "Shared objects the offset takes at least (the nearest, where fewer lie within offset_radius_m)."}
          shift_m: {type: number, exclusiveMinimum: 0, default: 3.0, description: "Before two sequences' elements are matched within fuse_m, the second's frame is shifted onto the first's by the median offset of their mutual nearest elements within this distance (m), refined within fuse_m."}
      gate:
        type: object
        additionalProperties: false
        default: {}
        description: "Per detection: the LiDAR points in its mask, background behind it rejected by depth clustering (parallax)."
        properties:
          gap_m: {type: number, exclusiveMinimum: 0, default: 0.5, description: A depth jump larger than gap_m + gap_rel * depth splits clusters (m).}
          gap_rel: {type: number, minimum: 0, default: 0.03, description: Depth-proportional part of that jump.}
          min_cluster_fraction: {type: number, exclusiveMinimum: 0, maximum: 1, default: 0.2, description: The nearest cluster with at least this share of the largest one is kept.}
          max_edge_points: {type: integer, minimum: 3, default: 150, description: Outline rays kept per detection (evenly spaced).}
          occlusion_px: {type: integer, minimum: 0, default: 2, description: "Outline points this close to another detection's mask in the frame are not rays (px): where masks meet, the nearer object hides the farther one's silhouette."}
      association:
        type: object
        additionalProperties: false
        default: {}
        description: Detections of one object across frames, class-consistent, in the world frame.
        properties:
          gate_m: {type: number, exclusiveMinimum: 0, default: 0.8, description: A detection joins the nearest element of its class within this distance (m).}
          merge_m: {type: number, minimum: 0, default: 0.6, description: Elements of one class closer than this are merged (m).}
          min_observations: {type: integer, minimum: 1, default: 3, description: Elements with fewer detections are rejected (one-off false positives).}
      fit:
        type: object
        additionalProperties: false
        default: {}
        description: Least squares (soft-L1) over point-to-surface distances and outline rays.
        properties:
          point_sigma_m: {type: number, exclusiveMinimum: 0, default: 0.03, description: 1-sigma of a point's distance to the surface (m).}
          pixel_sigma: {type: number, exclusiveMinimum: 0, default: 0.7, description: 1-sigma of a mask outline (px).}
          loss_scale: {type: number, exclusiveMinimum: 0, default: 2.0, description: Knee of the soft-L1 loss, in sigmas.}
          tilt_sigma: {type: number, exclusiveMinimum: 0, default: 0.01, description: Prior 1-sigma of a cylinder's tilt (m per m).}
          fit_tilt: {type: boolean, default: true, description: Fit a small tilt of the cylinder axis.}
          max_points: {type: integer, minimum: 10, default: 3000, description: Points per element used (evenly thinned).}
          max_rays: {type: integer, minimum: 10, default: 3000, description: Outline rays per element used (evenly thinned).}
          end_sigma_m: {type: number, exclusiveMinimum: 0, default: 2.0, description: "Weak prior of a cylinder's ends at its points' extent (m), for ends no image shows."}
          top_margin_m: {type: number, minimum: 0, default: 0.25, description: "How far a cylinder's top may rise above its highest evidence (m): its points, or the height its views' outline rays reach at the axis (see top_views). About 8 sigmas of a point; nothing above the evidence holds a top up."}
          top_views: {type: integer, minimum: 1, default: 3, description: "Views whose outline rays must reach a height for it to bound a cylinder's top (every view where fewer saw it): one or two stray detections of a taller object behind do not hold a top up."}
          foot_margin_m: {type: number, minimum: 0, default: 0.25, description: "How far a cylinder's foot may sink below its lowest evidence (m): its points, or the height its views' outline rays reach down to at the axis (see foot_views); the mirror of top_margin_m."}
          foot_views: {type: integer, minimum: 1, default: 3, description: "Views whose outline rays must reach down to a height for it to bound a cylinder's foot (every view where fewer saw it): one stray detection of something low does not pull a hanging light down to it."}
          trim_sigmas: {type: number, exclusiveMinimum: 0, default: 3.0, description: The refit drops residuals beyond this many robust sigmas.}
          min_plane_points: {type: integer, minimum: 3, default: 15, description: A plate with this many points takes its facing from their plane.}
          max_radius_m: {type: number, exclusiveMinimum: 0, default: 0.5, description: "Largest cylinder radius (m); points and rays farther from the axis (a mast's arm) are not its own."}
      threads: {type: integer, minimum: 1, maximum: 64, default: 2, description: "Processes that fit the elements of one sequence side by side (also the rule's threads; Snakemake lowers it to --cores). The map is the same for any count."}
      min_points: {type: integer, minimum: 3, default: 5, description: "Elements with fewer points are fitted from their outline rays alone (ray-only), when their views determine them."}
      min_ray_baseline_deg: {type: number, exclusiveMinimum: 0, default: 3.0, description: "A ray-only element needs two views whose lines of sight to it differ by this angle (deg, parallax)."}
      max_ray_sigma_m: {type: number, exclusiveMinimum: 0, default: 0.03, description: "A ray-only fit whose 1-sigma of x or y exceeds this is rejected: not determined (m)."}
      min_views: {type: integer, minimum: 1, default: 2, description: Elements seen in fewer frames are rejected (degenerate).}
      min_detection_rate: {type: number, minimum: 0, maximum: 1, default: 0.2, description: "look_alike_test rate: elements detected in fewer of the frames that could see them are rejected (look-alikes)."}
      look_alike_test: {type: string, enum: [rate, binomial, estimated], default: estimated, description: "How an element is told from a look-alike (tree trunk, bollard) by its k detections in the n frames that could see it (xdmap.mapping.lookalike). rate: k/n below min_detection_rate is rejected. binomial: rejected unless a look-alike, detected with look_alike_rate per frame, would reach k with a chance of at most look_alike_alpha. estimated: the same test at the rate estimated from the sequence's own candidates (a binomial mixture, no truth)."}
      look_alike_rate: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1, default: 0.05, description: "look_alike_test binomial: the detector's chance of detecting a look-alike (tree trunk, bollard) in a frame that could see it, the null hypothesis of the test (measure it for a real detector, or use estimated); estimated: the fallback where too few candidates give an estimate."}
      look_alike_alpha: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1, default: 0.001, description: "look_alike_test binomial or estimated: an element is kept when a look-alike would be detected in as many of the frames that could see it with at most this chance (one-sided binomial test of its k detections in n frames); else it is rejected as a look-alike."}
      look_alike_min_visible: {type: integer, minimum: 1, default: 10, description: "look_alike_test estimated: candidates seen in fewer frames take no part in estimating the rate (they are still tested)."}
      visibility:
        type: object
        additionalProperties: false
        default: {}
        description: "Frames that could see an element (the detection rate's denominator): in view, within its detection range, and not occluded by the frame's LiDAR scan between the camera and the element's centre."
        properties:
          window_deg: {type: number, exclusiveMinimum: 0, default: 1.0, description: "Half-width of the window around the element centre's projection whose LiDAR points test the line of sight (deg)."}
          margin_m: {type: number, minimum: 0, default: 1.0, description: "A LiDAR point in the window that is nearer than the element's centre by more than this (plus its radius or half-width) lies between the camera and it (m)."}
          min_share: {type: number, exclusiveMinimum: 0, maximum: 1, default: 0.7, description: "The line of sight is occluded when at least this share of the window's points lie in front (none in the window: not occluded)."}
      facing:
        type: object
        additionalProperties: false
        default: {}
        description: "Which way a sign faces, from its post: the post's LiDAR points below the plate, else a mapped pole behind it, else (counted) the cameras that saw it."
        properties:
          post_radius_m: {type: number, minimum: 0, default: 0.5, description: A pole of the map this close to a sign is its post; the sign faces away from it (m).}
          column_halfwidth_m: {type: number, exclusiveMinimum: 0, default: 0.15, description: "The post column below an unposted sign: half its width across the plate (m)."}
          column_depth_m: {type: number, exclusiveMinimum: 0, default: 0.3, description: "The post column: how far it reaches either side of the plate's plane (m)."}
          column_height_m: {type: number, exclusiveMinimum: 0, default: 1.5, description: "The post column: its height below the plate's lower edge (m)."}
          column_gap_m: {type: number, minimum: 0, default: 0.05, description: "The post column starts this far below the lower edge (m), clear of the plate's own points."}
          post_offset_m: {type: number, exclusiveMinimum: 0, default: 0.03, description: "A post whose column points lie (median) farther than this in front of the plane, towards the sensor, stands between the sensor and the plate: the sensor sees the back (m)."}
          min_points: {type: integer, minimum: 1, default: 5, description: Column points needed to decide the facing from the post.}
          search_m: {type: number, exclusiveMinimum: 0, default: 50, description: "Scans searched for a sign's post: those taken within this distance of it (m); some signs are seen only from across a junction."}
          max_frames: {type: integer, minimum: 1, default: 20, description: "Scans searched for a sign's post: at most this many, the nearest."}
  evaluation:
    type: object
    additionalProperties: false
    default: {}
    description: Evaluation against the synthetic truth (only rules that score read truth/).
    properties:
      match_m: {type: number, exclusiveMinimum: 0, default: 0.5, description: An element matches a true object of its class within this distance (m).}
      max_route_m: {type: number, exclusiveMinimum: 0, default: 50, description: Objects and elements farther from the route are not scored (m).}
      min_detections: {type: integer, minimum: 1, default: 3, description: True objects seen by fewer detections are not scored.}
      reprojection_every: {type: integer, minimum: 1, default: 5, description: Reprojection IoU is scored on every n-th frame.}
      breakdown_variants:
        type: array
        description: "XD-MAP variants whose label losses are broken down by distance and by reason (rule label_breakdown; tables label_by_distance, label_losses, label_loss_objects)."
        items: {type: string, pattern: "^xdmap_r[0-9]+_f[0-9]+(p[0-9]+)?_(mc|nomc)$"}
        default: [xdmap_r50_f10_mc]
      breakdown_bin_m: {type: number, exclusiveMinimum: 0, default: 10, description: Width of the distance bins of the label breakdown (m); the last of breakdown_bins is open-ended.}
      breakdown_bins: {type: integer, minimum: 1, maximum: 100, default: 10, description: Number of distance bins of the label breakdown.}
      reprojection_range_m: {type: number, exclusiveMinimum: 0, default: 60, description: Elements farther than this are not drawn into the camera (m).}
      reprojection_min_pixels: {type: integer, minimum: 1, default: 10, description: True instances with fewer visible pixels in a frame are not scored for reprojection.}
  labels:
    type: object
    additionalProperties: false
    default: {}
    description: Pseudo labels (architecture section 5) for every variant of the experiment matrix.
    properties:
      chunks:
        type: integer
        minimum: 1
        maximum: 1000
        default: 1
        description: "Each variant's labels of a sequence are rendered in this many even parts of its frames, parallel jobs (rule render_labels_part, Snakemake scatter-gather), joined into labels.npz by join_labels (the same bytes as one render_labels job); 1: one render_labels job."
      variants:
        type: array
        description: "Variants to render, {xdmap|b1|b2}_r<range m>_f<rate Hz, p for a point>_{mc|nomc}; default: the paper's matrix (12)."
        items: {type: string, pattern: "^(xdmap|b1|b2)_r[0-9]+_f[0-9]+(p[0-9]+)?_(mc|nomc)$"}
        default: [b1_r50_f10_nomc, b1_r50_f10_mc, b2_r50_f10_nomc, b2_r50_f10_mc, xdmap_r50_f10_nomc, xdmap_r50_f10_mc, xdmap_r30_f10_nomc, xdmap_r30_f10_mc, xdmap_r70_f10_nomc, xdmap_r70_f10_mc, xdmap_r50_f0p5_mc, xdmap_r50_f2_mc]
      export:
        type: array
        description: Variants exported as SemanticKITTI (.bin + .label + yaml) and COCO panoptic (PNG + JSON) to results/exports/{variant}/{seq}/.
        items: {type: string, pattern: "^(xdmap|b1|b2)_r[0-9]+_f[0-9]+(p[0-9]+)?_(mc|nomc)$"}
        default: [xdmap_r50_f10_mc]
      min_area_deg2: {type: number, minimum: 0, default: 0.12, description: "XD-MAP elements whose silhouette covers less of the view are not rendered (square degrees of azimuth x elevation; the paper's 2 pixels of a 128 x 1812 sensor are 0.12). An angle, so it keeps the same objects at any resolution."}
      dilate_deg: {type: number, minimum: 0, maximum: 2, default: 0.1987, description: "Dilation of every XD-MAP primitive (degrees at its range; the paper's one pixel of 1812 columns is 0.1987). Grown rims fill only pixels no primitive covers. 0: no dilation."}
      margin_traffic_light_m: {type: number, minimum: 0, default: 0.05, description: Radius margin of traffic lights for 3D labels (m).}
      margin_pole_m: {type: number, minimum: 0, default: 0.07, description: Radius margin of poles for 3D labels (m).}
      sign_depth_m: {type: number, exclusiveMinimum: 0, default: 0.10, description: Signs are extruded to boxes this deep for 3D labels (m).}
      baseline_depth_percentile: {type: number, minimum: 0, maximum: 100, default: 30, description: "XD-B1: the depth of a mask, a percentile of its LiDAR depths."}
      b1_depth_margin_m: {type: number, exclusiveMinimum: 0, default: 0.5, description: "XD-B1: points within this range of the lifted mask take its label (m)."}
      panoptic_min_points: {type: integer, minimum: 1, default: 1, description: Segments with fewer pixels are left out of PQ (semantic-kitti-api uses 30 at 64 beams).}
  training:
    type: object
    additionalProperties: false
    default: {}
    description: LiDAR models trained on each variant's labels and evaluated on the evaluated test frames (architecture section 7).
    properties:
      device: {enum: [auto, cpu, cuda], default: auto, description: "Where models train and predict: auto (CUDA when torch finds it, else CPU), cpu, or cuda (an error without CUDA)."}
      threads: {type: integer, minimum: 1, maximum: 64, default: 1, description: "Torch threads per job (also the rule's threads). One per job, two jobs side by side, is fastest on 2 cores."}
      seeds: {type: integer, minimum: 1, maximum: 20, default: 3, description: Models trained per variant of the key comparisons (seed_variants); their spread decides whether a claim is conclusive.}
      seed_variants:
        type: array
        description: Variants trained with `seeds` seeds; every other variant is trained once.
        items: {type: string, pattern: "^(xdmap|b1|b2)_r[0-9]+_f[0-9]+(p[0-9]+)?_(mc|nomc)$"}
        default: [b1_r50_f10_mc, b2_r50_f10_mc, xdmap_r50_f10_mc]
      reference_variant: {type: string, pattern: "^xdmap_r[0-9]+_f[0-9]+(p[0-9]+)?_(mc|nomc)$", default: xdmap_r50_f10_mc, description: "The paper's protocol: these XD-MAP labels of the test frames are the reference of the *_protocol tables."}
      bootstrap_samples: {type: integer, minimum: 100, default: 1000, description: Resamples of the evaluated frames for the confidence intervals.}
      diagnostic_frames: {type: integer, minimum: 0, maximum: 10000, default: 20, description: "Training frames (spread evenly) on which the evaluation log shows what each model predicts per class, beside the test frames (xdmap.learn.diagnostics); 0: test frames only."}
      inference:
        type: object
        additionalProperties: false
        default: {}
        description: "Mask2Former's panoptic inference (2D panoptic models)."
        properties:
          score_threshold: {type: number, minimum: 0, maximum: 1, default: 0.5, description: "A query is kept when its most likely class is an object class with probability above this (Mask2Former's object_mask_threshold, 0.8)."}
          overlap_threshold: {type: number, minimum: 0, maximum: 1, default: 0.8, description: "A kept query's segment is dropped when the pixels it wins are fewer than this share of its own mask (Mask2Former's overlap_threshold, 0.8)."}
      augment:
        type: object
        additionalProperties: false
        default: {}
        description: Augmentations of range images and point clouds (no RGB augmentation, as in the paper).
        properties:
          yaw: {type: boolean, default: true, description: Random rotation about z (a column roll that wraps at the seam; the same rotation of the points).}
          mirror: {type: boolean, default: true, description: Mirror y -> -y with probability 1/2.}
          point_dropout: {type: number, minimum: 0, maximum: 0.9, default: 0.1, description: Share of returns dropped.}
      semantic2d: {$ref: "#/$defs/semantic2d", default: {}}
      panoptic2d: {$ref: "#/$defs/panoptic2d", default: {}}
      semantic3d: {$ref: "#/$defs/semantic3d", default: {}}
  semantic2d:
    type: object
    additionalProperties: false
    default: {}
    description: "Mask2Former, 2D semantic: one mask per class present."
    properties:
      variants:
        type: array
        description: Variants whose labels train a model of this task (each must be in labels.variants); empty trains none.
        items: {type: string, pattern: "^(xdmap|b1|b2)_r[0-9]+_f[0-9]+(p[0-9]+)?_(mc|nomc)$"}
        default: [b1_r50_f10_nomc, b1_r50_f10_mc, b2_r50_f10_nomc, b2_r50_f10_mc, xdmap_r50_f10_nomc, xdmap_r50_f10_mc, xdmap_r30_f10_nomc, xdmap_r30_f10_mc, xdmap_r70_f10_nomc, xdmap_r70_f10_mc, xdmap_r50_f0p5_mc, xdmap_r50_f2_mc]
      epochs: {type: [number, "null"], exclusiveMinimum: 0, default: null, description: "If set, steps = epochs x the training frames at the full frame rate / batch_size (the same for every variant); steps is then ignored."}
      steps: {type: integer, minimum: 1, default: 300, description: "Optimiser steps, the same for every variant (a lower rate means fewer distinct samples, not fewer steps)."}
      batch_size: {type: integer, minimum: 1, default: 4, description: Samples per step.}
      crop_columns: {type: integer, minimum: 0, default: 0, description: "Each sample cropped to this many columns (wrapping at the seam) centred on a labelled pixel: a class drawn uniformly among those the frame's labels hold, background included, then one of its pixels; the same rule for every label set. 0: whole frames."}
      lr: {type: number, exclusiveMinimum: 0, default: 0.002, description: Base learning rate (AdamW).}
      backbone_multiplier: {type: number, exclusiveMinimum: 0, default: 0.4, description: Factor on the backbone's learning rate.}
      weight_decay: {type: number, minimum: 0, default: 0.05, description: AdamW weight decay.}
      schedule: {enum: [onecycle, poly, constant], default: onecycle, description: "Learning-rate schedule: onecycle (warm-up, cosine decay), poly (power 0.9 after a linear warm-up, Mask2Former's) or constant."}
      warmup_steps: {type: integer, minimum: 0, default: 30, description: Steps of linear warm-up.}
      checkpoint_every: {type: integer, minimum: 1, default: 50, description: Steps between resume checkpoints (a killed job resumes from the last one).}
      log_every: {type: integer, minimum: 1, default: 10, description: Steps between progress lines in the log.}
      runtime_min: {type: integer, minimum: 1, default: 60, description: Runtime a cluster job asks for (min).}
      model: {$ref: "#/$defs/mask2former", default: {}}
  panoptic2d:
    type: object
    additionalProperties: false
    default: {}
    description: "Mask2Former, 2D panoptic: one mask per thing instance, background as stuff."
    properties:
      variants:
        type: array
        description: Variants whose labels train a model of this task (each must be in labels.variants); empty trains none.
        items: {type: string, pattern: "^(xdmap|b1|b2)_r[0-9]+_f[0-9]+(p[0-9]+)?_(mc|nomc)$"}
        default: [b1_r50_f10_nomc, b1_r50_f10_mc, b2_r50_f10_nomc, b2_r50_f10_mc, xdmap_r50_f10_nomc, xdmap_r50_f10_mc, xdmap_r30_f10_nomc, xdmap_r30_f10_mc, xdmap_r70_f10_nomc, xdmap_r70_f10_mc, xdmap_r50_f0p5_mc, xdmap_r50_f2_mc]
      epochs: {type: [number, "null"], exclusiveMinimum: 0, default: null, description: "If set, steps = epochs x the training frames at the full frame rate / batch_size (the same for every variant); steps is then ignored."}
      steps: {type: integer, minimum: 1, default: 300, description: "Optimiser steps, the same for every variant (a lower rate means fewer distinct samples, not fewer steps)."}
      batch_size: {type: integer, minimum: 1, default: 4, description: Samples per step.}
      crop_columns: {type: integer, minimum: 0, default: 0, description: "Each sample cropped to this many columns (wrapping at the seam) centred on a labelled pixel: a class drawn uniformly among those the frame's labels hold, background included, then one of its pixels; the same rule for every label set. 0: whole frames."}
      lr: {type: number, exclusiveMinimum: 0, default: 0.002, description: Base learning rate (AdamW).}
      backbone_multiplier: {type: number, exclusiveMinimum: 0, default: 0.4, description: Factor on the backbone's learning rate.}
      weight_decay: {type: number, minimum: 0, default: 0.05, description: AdamW weight decay.}
      schedule: {enum: [onecycle, poly, constant], default: onecycle, description: "Learning-rate schedule: onecycle (warm-up, cosine decay), poly (power 0.9 after a linear warm-up, Mask2Former's) or constant."}
      warmup_steps: {type: integer, minimum: 0, default: 30, description: Steps of linear warm-up.}
      checkpoint_every: {type: integer, minimum: 1, default: 50, description: Steps between resume checkpoints (a killed job resumes from the last one).}
      log_every: {type: integer, minimum: 1, default: 10, description: Steps between progress lines in the log.}
      runtime_min: {type: integer, minimum: 1, default: 60, description: Runtime a cluster job asks for (min).}
      model: {$ref: "#/$defs/mask2former", default: {}}
  semantic3d:
    type: object
    additionalProperties: false
    default: {}
    description: "Cylinder3D, 3D semantic (AdamW, CE + Lovasz-softmax)."
    properties:
      variants:
        type: array
        description: Variants whose labels train a model of this task (each must be in labels.variants); empty trains none.
        items: {type: string, pattern: "^(xdmap|b1|b2)_r[0-9]+_f[0-9]+(p[0-9]+)?_(mc|nomc)$"}
        default: [b1_r50_f10_mc, b2_r50_f10_mc, xdmap_r50_f10_nomc, xdmap_r50_f10_mc, xdmap_r30_f10_mc, xdmap_r70_f10_mc, xdmap_r50_f0p5_mc, xdmap_r50_f2_mc]
      epochs: {type: [number, "null"], exclusiveMinimum: 0, default: null, description: "If set, steps = epochs x the training frames at the full frame rate / batch_size (the same for every variant); steps is then ignored."}
      steps: {type: integer, minimum: 1, default: 150, description: "Optimiser steps, the same for every variant (a lower rate means fewer distinct samples, not fewer steps)."}
      batch_size: {type: integer, minimum: 1, default: 1, description: Samples per step.}
      lr: {type: number, exclusiveMinimum: 0, default: 0.003, description: Base learning rate (AdamW).}
      backbone_multiplier: {type: number, exclusiveMinimum: 0, default: 1.0, description: Factor on the backbone's learning rate.}
      weight_decay: {type: number, minimum: 0, default: 0.01, description: AdamW weight decay.}
      schedule: {enum: [onecycle, poly, constant], default: onecycle, description: "Learning-rate schedule: onecycle (warm-up, cosine decay), poly (power 0.9 after a linear warm-up, Mask2Former's) or constant."}
      warmup_steps: {type: integer, minimum: 0, default: 20, description: Steps of linear warm-up.}
      checkpoint_every: {type: integer, minimum: 1, default: 50, description: Steps between resume checkpoints (a killed job resumes from the last one).}
      log_every: {type: integer, minimum: 1, default: 10, description: Steps between progress lines in the log.}
      runtime_min: {type: integer, minimum: 1, default: 60, description: Runtime a cluster job asks for (min).}
      model: {$ref: "#/$defs/cylinder3d", default: {}}
  mask2former:
    type: object
    additionalProperties: false
    description: "Mask2Former (transformers) on 5-channel range images, built from these sizes (no download). Defaults: a ~1.5 M-parameter ResNet for one CPU core; config/paper.yaml holds the paper's Swin-T."
    properties:
      backbone: {enum: [resnet, swin], default: resnet, description: Backbone family.}
      embedding_size: {type: integer, minimum: 1, default: 32, description: "ResNet: stem channels."}
      hidden_sizes: {type: array, items: {type: integer, minimum: 1}, minItems: 4, maxItems: 4, default: [32, 64, 128, 256], description: "ResNet: channels of the 4 stages."}
      depths: {type: array, items: {type: integer, minimum: 1}, minItems: 4, maxItems: 4, default: [1, 1, 1, 1], description: Blocks per stage of the backbone (ResNet or Swin).}
      layer_type: {enum: [basic, bottleneck], default: basic, description: "ResNet: block type."}
      embed_dim: {type: integer, minimum: 1, default: 96, description: "Swin: embedding width."}
      num_heads: {type: array, items: {type: integer, minimum: 1}, minItems: 4, maxItems: 4, default: [3, 6, 12, 24], description: "Swin: attention heads per stage."}
      window_size: {type: integer, minimum: 1, default: 7, description: "Swin: attention window (patches)."}
      drop_path_rate: {type: number, minimum: 0, maximum: 1, default: 0.0, description: "Swin: stochastic depth."}
      feature_size: {type: integer, minimum: 32, default: 64, description: Pixel decoder channels (a multiple of 32).}
      mask_feature_size: {type: integer, minimum: 1, default: 64, description: Mask embedding channels.}
      encoder_layers: {type: integer, minimum: 1, default: 2, description: Deformable-attention layers of the pixel decoder.}
      encoder_feedforward_dim: {type: integer, minimum: 1, default: 128, description: Their feed-forward width.}
      hidden_dim: {type: integer, minimum: 1, default: 64, description: Transformer decoder width.}
      decoder_layers: {type: integer, minimum: 1, default: 3, description: Masked-attention decoder layers (the paper 9).}
      num_attention_heads: {type: integer, minimum: 1, default: 4, description: Attention heads of the decoders.}
      dim_feedforward: {type: integer, minimum: 1, default: 128, description: Decoder feed-forward width.}
      num_queries: {type: integer, minimum: 1, default: 16, description: Object queries.}
      train_num_points: {type: integer, minimum: 0, default: 0, description: "Labelled pixels drawn per image (uniformly) for the matching and the mask losses; 0: every labelled pixel. Pixels that no target mask holds (ignore, no return) never count (xdmap.learn.mask_loss)."}
      class_weight: {type: number, minimum: 0, default: 2.0, description: Weight of the classification loss.}
      mask_weight: {type: number, minimum: 0, default: 5.0, description: Weight of the mask BCE loss.}
      dice_weight: {type: number, minimum: 0, default: 5.0, description: Weight of the mask dice loss.}
      no_object_weight: {type: number, minimum: 0, default: 0.1, description: Classification weight of the no-object class.}
      pixel_ce_weight: {type: number, minimum: 0, default: 2.0, description: "Weight of the auxiliary per-pixel cross-entropy on the semantic inference's class scores, on every decoder layer (0: off, as Mask2Former)."}
      pixel_ce_balance: {type: number, minimum: 0, maximum: 1, default: 0, description: "Class weights of the pixel cross-entropy: (1 / share of the class's pixels in the variant's training labels) ** this, scaled to a pixel mean of 1 (0: every pixel 1). Computed from each label set's own labels: one rule for all."}
      mask_points: {type: integer, minimum: 0, default: 0, description: "Scored pixels per matched mask for its BCE and dice, chosen as Mask2Former chooses its points: oversample_ratio x as many drawn uniformly, the importance_sample_ratio share nearest the mask's decision boundary kept, the rest drawn uniformly (Mask2Former 12544); 0: every scored pixel."}
      oversample_ratio: {type: number, minimum: 1, default: 3.0, description: "Candidates per point of mask_points (Mask2Former's 3)."}
      importance_sample_ratio: {type: number, minimum: 0, maximum: 1, default: 0.75, description: "Share of mask_points taken by uncertainty, the rest uniform (Mask2Former's 0.75)."}
      balanced_mask_bce: {type: boolean, default: false, description: "A mask's BCE (loss and matching cost) as the mean of its mean over the mask's pixels and over the other labelled pixels, so that thin objects are not outweighed by their negatives (false: the mean over every labelled pixel, Mask2Former's)."}
      column_scale: {type: integer, minimum: 1, maximum: 8, default: 1, description: "Each input column repeated this many times before the network, the mask logits averaged back per column: a mask cell 4 / column_scale columns wide (a 1-column pole fills its cell at 4; the cost grows about as the factor)."}
      tile_columns: {type: integer, minimum: 0, default: 0, description: "Inference cuts each frame into tiles of this many columns (the last wrapping at the seam), each predicted alone; 0: whole frames. Mask2Former's sine position embeddings are normalised to the image size, so a model trained on crops (crop_columns) predicts best at the crop width; an object across a tile border becomes two segments."}
      pretrained: {type: [string, "null"], default: null, description: "A local checkpoint folder (save_pretrained output) to start from; null trains from scratch. Nothing is downloaded."}
  cylinder3d:
    type: object
    additionalProperties: false
    description: "Cylinder3D: cylindrical partition, point MLP with scatter-max, asymmetric sparse U-Net with DDCM, point-wise head."
    properties:
      grid: {type: array, items: {type: integer, minimum: 1}, minItems: 3, maxItems: 3, default: [240, 180, 16], description: "Bins in (rho, phi, z) (Cylinder3D and config/paper.yaml: 480 x 360 x 32; halved per axis for one CPU core)."}
      rho_m: {type: array, items: {type: number, minimum: 0}, minItems: 2, maxItems: 2, default: [0.0, 72.0], description: "Horizontal range of the grid (m); widened past SemanticKITTI's 50 m to cover the 70 m variant. Points beyond are clipped into the last bins."}
      z_m: {type: array, items: {type: number}, minItems: 2, maxItems: 2, default: [-4.0, 10.0], description: "Height range in the LiDAR frame (m); SemanticKITTI's z <= 2 m would cut off signs and traffic lights."}
      init_size: {type: integer, minimum: 1, default: 4, description: Channels of the first U-Net level (Cylinder3D and config/paper.yaml 32).}
      point_mlp: {type: array, items: {type: integer, minimum: 1}, minItems: 1, default: [32, 64, 128], description: "Widths of the point MLP (Cylinder3D: 64, 128, 256, 256)."}
      compress: {type: integer, minimum: 1, default: 16, description: Voxel feature width entering the U-Net.}
      levels: {type: integer, minimum: 1, maximum: 6, default: 4, description: Down and up blocks of the U-Net.}
      height_pool_levels: {type: integer, minimum: 0, maximum: 6, default: 2, description: How many of the first down blocks also halve z.}
      head_hidden: {type: integer, minimum: 1, default: 64, description: Hidden width of the point-wise head.}
      sparse_backend: {enum: [auto, torch, spconv], default: auto, description: "Sparse convolution: auto (spconv where CUDA and spconv are present, else the plain-torch one that trains on CPU), torch, or spconv."}
  browser:
    type: object
    additionalProperties: false
    default: {}
    description: "The frame browser of every sequence (rule frame_browser, results/browser/{seq}/index.html; README: Frame browser)."
    properties:
      frames: {type: integer, minimum: 1, maximum: 2000, default: 40, description: "Frames shown besides the evaluated test frames (always shown), spread evenly over the variant's rendered frames."}
      variant: {type: string, pattern: "^xdmap_r[0-9]+_f[0-9]+(p[0-9]+)?_(mc|nomc)$", default: xdmap_r50_f10_mc, description: "The XD-MAP variant shown (one of labels.variants); its frames, and its motion compensation for the range image."}
      baselines:
        type: array
        description: "The baselines shown beside it (each one of labels.variants, rendered at the variant's frames): B1 then B2."
        items: {type: string, pattern: "^(b1|b2)_r[0-9]+_f[0-9]+(p[0-9]+)?_(mc|nomc)$"}
        default: [b1_r50_f10_mc, b2_r50_f10_mc]
        maxItems: 2
      bev_range_m: {type: number, exclusiveMinimum: 0, maximum: 500, default: 60, description: "Half the side of the bird's-eye view around the LiDAR (m)."}
      path_step_m: {type: number, exclusiveMinimum: 0, default: 2, description: "The car's path in the bird's-eye view: a point every this many metres."}
  studies:
    type: object
    additionalProperties: false
    default: {}
    description: "Studies that users run on purpose, each as its own target (README: Studies); `all` runs none of them."
    properties:
      resolution:
        type: object
        additionalProperties: false
        default: {}
        description: "LiDAR resolution study (target resolution_study): one sequence simulated, mapped, labelled and scored at each resolution, with its time per frame and the training cost each resolution adds. The camera, detections, estimated poses and split are the main run's."
        properties:
          sequence: {type: string, pattern: "^[a-z][a-z0-9_]*$", default: seq1, description: "The sequence driven at every resolution (one of `sequences`)."}
          lidars:
            type: array
            description: "Resolutions as ROWSxCOLUMNS; each replaces sensors.lidar rows and columns, the rest of the sensor (FOV, ranges, noise) stays. The run's own (sensors.lidar) must be among them: it is the baseline of the cost multiples and of the added training time."
            items: {type: string, pattern: "^[0-9]+x[0-9]+$"}
            minItems: 1
            uniqueItems: true
            default: ["32x1024", "64x1024", "128x1812"]
          variant: {type: string, pattern: "^xdmap_r[0-9]+_f[0-9]+(p[0-9]+)?_(mc|nomc)$", default: xdmap_r50_f10_mc, description: "The XD-MAP variant rendered, scored and trained at every resolution (one of labels.variants)."}
          train_steps: {type: integer, minimum: 2, maximum: 100, default: 10, description: "Optimiser steps timed per model and resolution on one batch's worth of the variant's training frames (CPU, training.threads); the mean of the steps after the first (one-off allocations) is reported."}
          scan_timing_every: {type: integer, minimum: 1, default: 10, description: "Every n-th frame's LiDAR scan is simulated once more alone and timed (the simulation's time per frame also holds the camera's)."}
      learning_curves:
        type: object
        additionalProperties: false
        default: {}
        description: "Learning-curve study (target learning_curves; README: Studies): each task's seed-0 model of each variant trained at every budget (a factor on its steps and warm-up) and scored on the test frames against the truth; budget 1 is the main run's model."
        properties:
          tasks:
            type: array
            items: {enum: [semantic2d, panoptic2d, semantic3d]}
            minItems: 1
            uniqueItems: true
            default: [semantic2d, panoptic2d, semantic3d]
            description: Tasks whose curves are drawn.
          variants:
            type: array
            description: "Variants trained at every budget, best first by the paper (the ordering table checks that order); each must be trained by every task of the study."
            items: {type: string, pattern: "^(xdmap|b1|b2)_r[0-9]+_f[0-9]+(p[0-9]+)?_(mc|nomc)$"}
            minItems: 1
            uniqueItems: true
            default: [xdmap_r50_f10_mc, b2_r50_f10_mc, b1_r50_f10_mc]
          budgets:
            type: array
            description: "Factors on each task's steps (or epochs) and warm-up; 1 (the main run's model) must be among them."
            items: {type: number, exclusiveMinimum: 0, maximum: 100}
            minItems: 2
            uniqueItems: true
            default: [0.5, 1, 2, 4]
