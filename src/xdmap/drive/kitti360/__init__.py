"""KITTI-360 importer: one drive of the public KITTI-360 layout -> a raw drive of the contract.

Modules: layout (paths; what the DAG imports), text, calibration, poses, velodyne, oxts, boxes,
importer (import_kitti360, import_sequence) and __main__ (the command line).

API::

    from xdmap.drive.kitti360.importer import import_kitti360
    report = import_kitti360(root, "2013_05_28_drive_0000_sync", out, sequence="k360_00", frames=(0, 999))
    python -m xdmap.drive.kitti360 ROOT DRIVE OUT --sequence NAME [--first N --last M] [--columns W]

Read, relative to ROOT (``{frame}`` = 10 digits, zero-padded; ``{drive}`` e.g. 2013_05_28_drive_0000_sync):
  calibration/calib_cam_to_pose.txt     "image_00: 12 numbers": T_pose_cam00, 3x4 row-major
  calibration/calib_cam_to_velo.txt     12 numbers in any line layout (as the devkit's np.loadtxt reads them):
                                        T_velo_cam00 (camera 00 -> Velodyne), 3x4 row-major
  calibration/perspective.txt           S_rect_00 (w h), R_rect_00 (9), P_rect_00 (12); other lines ignored
  data_3d_raw/{drive}/velodyne_points/data/{frame}.bin   float32 N x 4: x, y, z (m), reflectance (the
                                        contract's [0, 1]; values outside are clipped, counted and warned)
  data_3d_raw/{drive}/velodyne_points/timestamps.txt     line k: "YYYY-MM-DD HH:MM:SS.fffffffff" of frame k
  data_2d_raw/{drive}/image_00/data_rect/{frame}.png     rectified camera 00 (and image_00/timestamps.txt
                                                          if present)
  data_poses/{drive}/poses.txt          "frame r11 r12 r13 t1 r21 r22 r23 t2 r31 r32 r33 t3": T_world_pose
                                        (the pose frame is z down: r33 ~ -1 on level ground)
  data_poses/{drive}/oxts/ or data_poses_oxts/{drive}/oxts/   data/{frame}.txt (30 values, KITTI raw
                                        dataformat) and timestamps.txt
  data_3d_bboxes/train_full/{drive}.xml, else data_3d_bboxes/train/{drive}.xml (optional)
Every value is checked where it is read; a violation raises :class:`Kitti360Error` naming the file
(relative to ROOT), the field, what was expected and what was found. The drive is written with
DriveWriter (atomic, validated deep), synthetic: false, world_frame "kitti360".

Frames (``T_a_b`` maps b into a):
  world    KITTI-360's map frame of poses.txt and of the 3D boxes (x east, y north, z up, m). The devkit
           (kitti360Scripts convertOxtsPose) defines it as a Mercator projection, scale cos(48.9843445 deg),
           origin at 48.9843445 N 8.4295857 E (a lake in Karlsruhe), z = altitude.
  pose     KITTI-360's pose frame of poses.txt and calib_cam_to_pose.txt, the GPS/IMU: x forward, y RIGHT,
           z DOWN (the devkit's convertOxtsToPose; its postprocessPoses right-multiplies the OXTS pose by
           F = diag(1, -1, -1)). In the real calib_cam_to_pose.txt, camera y (down) maps to pose +z and the
           cameras sit at pose z = -0.65 m, above the IMU.
  vehicle  the project's vehicle frame, the same origin (the IMU) with x forward, y left, z up:
           T_pose_vehicle = F (F is its own inverse), so T_world_vehicle = T_world_pose @ F.
  oxts     the OXTS body frame of the packets' rates and velocities (the dataformat's x front, y left,
           z top; the devkit's OXTS pose R = Rz(yaw) Ry(pitch) Rx(roll)): the vehicle frame, so the
           odometry needs no further rotation, and poses.txt = OXTS pose @ F.
  lidar    = the Velodyne frame of the .bin files (x forward, y left, z up):
           T_vehicle_lidar = F @ T_pose_cam00 @ inv(T_velo_cam00). Both calibrations are of the *unrectified*
           camera 00.
  camera   = the rectified camera 00 (OpenCV axes) of data_rect. R_rect_00 rotates unrectified camera-00
           coordinates into rectified ones, p_rect = R_rect_00 p_cam00 (the devkit's cam2world = pose @
           camToPose @ inv(R_rect)), so T_vehicle_camera = F @ T_pose_cam00 @ inv(R_rect_00); K = P_rect_00[:, :3],
           no distortion. A non-zero P_rect_00[:, 3] = K b (zero for camera 00) moves the centre by -b.
World placements are those of the devkit (T_world_vehicle @ T_vehicle_lidar = poses.txt @ T_pose_velo).
Guards that fail the import: a converted vehicle whose z axis points down (a poses.txt row with r33 >= 0,
i.e. a pose frame already z up), a converted Velodyne or camera upside down (calibration in other axes),
and OXTS increments that disagree with poses.txt (below).
Rotations read from text (printed to ~10 digits) must be orthonormal within 1e-3 and are then
projected onto SO(3) (SVD), as the contract wants them exact to 1e-6.

Times, one clock for frames, points, GNSS and odometry: seconds since 00:00:00 of the date of the
first velodyne timestamp (the recording PC's clock).
  trigger  velodyne_points/timestamps.txt of the frame: taken as the moment the head faces forward (in
           KITTI the Velodyne triggers the cameras when facing forward); the image is its exposure.
  points   scans are as measured (not deskewed). The head turns clockwise seen from above, one turn per
           sweep, beginning and ending at the rear, so a point's time follows from its azimuth
           az = atan2(y, x) in (-pi, pi]:  t = t_trigger + sweep * ((pi - az) / (2 pi) - 0.5), within
           [-sweep/2, +sweep/2) of the trigger, increasing with the clockwise angle pi - az (decreasing
           with az), az = 0 (forward) at the trigger. column = floor((pi - az) / (2 pi) * columns): column 0
           at the rear, clockwise (format.py, SphericalLidar.project).
  sweep    the nominal NOMINAL_SWEEP_S (600 rpm), shortened to the shortest interval between kept triggers
           when timestamp jitter brings two closer (the contract forbids overlapping sweeps); logged.
           Triggers less than half a sweep after the previous kept one are glitches: the frame is left out.
  ring     the beam whose elevation (HDL64E_ELEVATIONS_DEG) is nearest to the point's elevation
           atan2(z, hypot(x, y)), 0 = highest. The table is the HDL-64E's nominal one (upper block 32
           lasers +2.0 to -8.33 deg in 1/3 deg steps, lower block 32 lasers -8.83 to -24.33 deg in 1/2 deg
           steps); pass your unit's table as ``elevations_deg``. The elevation is seen from the Velodyne
           origin, but each laser sits a few cm off it: near points (< ~10 m) can land on a neighbouring
           ring. Points beyond half a spacing past the end beams keep the end ring (counted). The median
           |elevation - beam| of points beyond 20 m is logged: a check of the table against the data.
  range    points at the origin or beyond ``max_range_m`` (120 m, the HDL-64E's) are dropped (counted).

Frames kept: those with a .bin (within [first, last]); left out, logged and counted per reason: no
timestamp, no image, image not within IMAGE_TOLERANCE_S of the trigger (when image timestamps exist),
outside the posed range [first, last frame of poses.txt], trigger glitch. Where poses.txt skips a
frame its pose is interpolated in time (translation linear, rotation slerp: se3.interpolate).

GNSS (gnss.parquet): every OXTS sample within the kept frames' span +- GNSS_MARGIN_S. lat/lon/alt go to
the world frame by the devkit's Mercator (above), then by one rigid transform per drive, a 2D fit (yaw
and xy shift) plus a z shift, estimated over the samples inside the posed span against the
(interpolated) poses.txt positions: poses.txt comes from KITTI-360's own localisation and need not sit
exactly on the Mercator frame. One transform per drive moves the GNSS track onto the world frame
without handing it the poses' shape (the residuals are GNSS errors). The fit and its residual RMS
are logged. With fewer than MIN_FIT_PAIRS pairs or a track shorter than MIN_FIT_SPAN_M the rotation
is not observable: the shift alone (median difference) is applied (logged); with no pair at all the
fixes stay in the Mercator frame (warned). The IMU is the vehicle origin, so a fix is the vehicle
position. sigma_xy = max(pos_accuracy, SIGMA_XY_FLOOR_M);
sigma_z = SIGMA_Z_FACTOR * sigma_xy (OXTS states no vertical accuracy; GNSS heights are ~2x worse).

Attitude (attitude.parquet): every OXTS sample's roll and pitch, the vehicle's tilt against gravity
(the dataformat's roll: left side up, pitch: front down; R = Rz(yaw) Ry(pitch) Rx(roll) of the
vehicle frame in the level Mercator frame, and the GNSS alignment turns about z alone, so they hold in
the world frame too), sigma SIGMA_TILT_RAD: the pose stage's roll/pitch reference instead of level.

Odometry (odometry.parquet): T_{v(t0) v(t1)} between consecutive OXTS samples (consecutive indices,
both present; a missing sample leaves a gap), in the vehicle (= OXTS body) frame: constant body twist over [t0, t1], the mean of the two
samples' body velocity and angular rate, T = exp((t1 - t0) [v; w]). Body velocity: vf, vl, vu are in
the level (heading-aligned) frame, so v = (Ry(pitch) Rx(roll))^T (vf, vl, vu) (roll: left side up,
pitch: front down, as the OXTS dataformat); w = (wx, wy, wz), body axes (the dataformat's x front,
y left, z top). Stated sigmas per increment: sigma_trans = max(vel_accuracy, SIGMA_VEL_FLOOR_MPS) dt,
sigma_rot = SIGMA_RATE_RADPS dt. The increments inside the posed span are compared with poses.txt's
relative motion (converted to the vehicle frame): the median differences are logged, and the import fails
when the median rotation difference exceeds ODOMETRY_MAX_MEDIAN_DEG per increment, or when most yaw
increments (those over YAW_SIGN_MIN_DEG) turn the other way than poses.txt's: the check of these frame
conventions on real data (a pose frame read with the wrong axes gives ~0.46 deg per 0.1 s step).

True objects (truth/objects.parquet, when a box XML exists): the static boxes (timestamp -1) of KITTI ids
(semanticId, kitti360Scripts helpers/labels.py kittiId) 21 pole and 22 smallpole -> pole, 23 traffic light
-> traffic_light, 24 traffic sign -> sign, whose annotated window [start_frame, end_frame] overlaps the
kept frames. ``transform`` (world <- box; the release's vertices are a unit cube, the scale is in the
transform) maps ``vertices`` into the world frame. Cylinders: x, y = centre, z = lowest vertex, height =
vertical extent, radius = mean horizontal half extent. Signs: shape 'plate' (the outline is not
annotated) at the centre, width = larger horizontal extent, height = vertical extent, yaw = the thinner
horizontal box axis, pointed at the nearest posed vehicle position (a box has no front).
instance = KITTI-360's global id (labels.py id * 1000 + instanceId, as in its instance images).
"""
