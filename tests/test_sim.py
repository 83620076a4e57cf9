"""The simulator is physically honest: rolling shutter, camera ids, GNSS noise, determinism."""

from __future__ import annotations

import filecmp
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.conftest import straight_city, straight_trajectory
from xdmap import labels
from xdmap.geometry import se3
from xdmap.geometry.pinhole import PinholeCamera
from xdmap.geometry.spherical import SphericalLidar
from xdmap.sim import sensors
from xdmap.sim.drive import Rig, camera_rotation, city_from_config, simulate_sequence, trigger_times
from xdmap.sim.scene import MovingCars, Scene, ray_box
from xdmap.sim.trajectory import drive

NO_NOISE = sensors.LidarNoise(range_sigma_m=0.0, dropout=0.0)


def _scene(city):
    return Scene(city, MovingCars.from_city(city, exclude=set())[0])


def test_rolling_shutter_displaces_a_static_pole_by_speed_times_dt(city_params):
    """A pole straight behind is cut by the seam: it is seen at the start and again at the end of
    the sweep. Between the two the car moved v * dt, so in the raw scan the pole's two halves sit
    v * dt apart along x -- the distortion motion compensation must undo."""
    speed = 12.0
    pole = {"kind": "pole", "shape": "cylinder", "x": -10.0, "y": 0.0, "z": 0.0, "radius": 0.1, "height": 4.0}
    scene = _scene(straight_city([pole], city_params))
    trajectory = straight_trajectory(speed, 10.0, x0=-speed * 5.0)  # at x = 0 at the trigger, t = 5 s
    lidar = SphericalLidar.uniform(8, 10.0, -10.0, 720, 0.1, 100.0, 0.5)
    T_vl = se3.make(np.eye(3), [0.0, 0.0, 1.0])
    scan, truth = sensors.lidar_scan(scene, lidar, T_vl, trajectory, 5.0, NO_NOISE, np.random.default_rng(0))
    on_pole = truth.object == 3
    start = on_pole & (scan.column < 10)
    end = on_pole & (scan.column > 710)
    assert start.sum() >= 4 and end.sum() >= 4
    dt = scan.t[end].mean() - scan.t[start].mean()
    assert dt == pytest.approx(0.1, abs=0.002)
    shift = scan.xyz[end, 0].mean() - scan.xyz[start, 0].mean()
    assert shift == pytest.approx(-speed * dt, abs=0.01)
    # and with the car standing still there is no displacement
    still, truth_still = sensors.lidar_scan(scene, lidar, T_vl, straight_trajectory(1e-6, 10.0), 5.0, NO_NOISE,
                                            np.random.default_rng(0))
    on = truth_still.object == 3
    assert abs(still.xyz[on & (still.column > 710), 0].mean() - still.xyz[on & (still.column < 10), 0].mean()) < 0.01


def test_lidar_ranges_and_labels_of_a_known_wall(city_params):
    """A facade 20 m ahead: every forward beam that hits it reports 20 m / cos(angle) in the LiDAR frame."""
    wall = {"kind": "building", "shape": "box", "x": 25.0, "y": 0.0, "z": 0.0, "length": 10.0, "width": 40.0,
            "height": 30.0, "yaw": 0.0}
    scene = _scene(straight_city([wall], city_params))
    lidar = SphericalLidar.uniform(4, 5.0, -5.0, 360, 0.1, 100.0, 0.5)
    scan, truth = sensors.lidar_scan(scene, lidar, se3.make(np.eye(3), [0, 0, 2.0]), straight_trajectory(1e-6, 10.0),
                                     5.0, NO_NOISE, np.random.default_rng(0))
    front = truth.object == 3
    assert front.sum() > 50
    assert np.allclose(scan.xyz[front, 0], 20.0, atol=1e-3)
    assert (truth.semantic[front] == labels.BACKGROUND).all() and (truth.instance[front] == 0).all()


def test_known_object_appears_in_camera_ids_where_it_projects(city_params):
    pole = {"kind": "pole", "shape": "cylinder", "x": 25.0, "y": 2.0, "z": 0.0, "radius": 0.15, "height": 6.0}
    sign = {"kind": "sign", "shape": "rectangle", "x": 30.0, "y": -3.0, "z": 2.5, "width": 1.0, "height": 0.8,
            "yaw": np.pi}
    scene = _scene(straight_city([pole, sign], city_params))
    camera = PinholeCamera.from_hfov(320, 120, 100.0)
    T_vc = se3.make(camera_rotation(0.0), [1.7, 0.2, 1.5])
    trajectory = straight_trajectory(1e-6, 10.0)
    _, ids = sensors.camera_image(scene, camera, camera.pixel_rays(), T_vc, trajectory, 5.0, 0.0,
                                  np.random.default_rng(0))
    T_cw = se3.inverse(trajectory.poses(np.array([5.0]))[0] @ T_vc)
    for oid, point in ((3, [25.0 - 0.15, 2.0, 3.0]), (4, [30.0 - 0.011, -3.0, 2.5])):
        uv, ok = camera.project(se3.apply(T_cw, np.array([point])))
        col, row = np.rint(uv[0]).astype(int)
        assert ok[0] and camera.in_image(uv)[0]
        assert ids[row, col] == oid
    assert ids[0, 0] == 0  # sky
    assert set(np.unique(ids)) <= {0, 1, 2, 3, 4}  # sky, road, sidewalks, the two objects


def test_ray_box_known_distance_and_normal():
    d, n = ray_box(np.array([[0.0, 0.0, 1.0]]), np.array([[1.0, 0.0, 0.0]]), np.array([[10.0, 0.0]]), np.array([0.0]),
                   np.array([4.0, 2.0, 1.5]))
    assert d[0] == pytest.approx(8.0) and np.allclose(n[0], [-1.0, 0.0, 0.0])
    miss, _ = ray_box(np.array([[0.0, 0.0, 2.0]]), np.array([[1.0, 0.0, 0.0]]), np.array([[10.0, 0.0]]),
                      np.array([0.3]), np.array([4.0, 2.0, 1.5]))
    assert np.isinf(miss[0])


@pytest.mark.parametrize("bias_sigma", [0.0, 0.4])
def test_gnss_noise_statistics_match_the_config(bias_sigma):
    noise = sensors.GnssNoise(rate_hz=10.0, sigma_xy_m=0.3, sigma_z_m=0.5, bias_sigma_m=bias_sigma, bias_tau_s=2.0)
    trajectory = straight_trajectory(10.0, 4000.0)
    fixes = sensors.gnss_fixes(trajectory, noise, np.random.default_rng(3))
    truth = trajectory.poses(fixes["t"].to_numpy())[:, :3, 3]
    err = fixes[["x", "y", "z"]].to_numpy() - truth
    expected = np.sqrt(np.array([0.3, 0.3, 0.5]) ** 2 + bias_sigma**2)
    assert np.allclose(err.std(axis=0), expected, rtol=0.05)
    assert np.all(np.abs(err.mean(axis=0)) < 0.05)
    assert (fixes["sigma_xy"] == 0.3).all() and (fixes["sigma_z"] == 0.5).all()
    # the bias is correlated over time, the white noise is not
    lag1 = np.corrcoef(err[1:, 0], err[:-1, 0])[0, 1]
    assert lag1 == pytest.approx(bias_sigma**2 * np.exp(-0.05) / expected[0] ** 2, abs=0.05)


def test_odometry_drifts_by_its_scale_error_and_gyro_bias():
    noise = sensors.OdometryNoise(rate_hz=100.0, sigma_trans_m=1e-9, sigma_rot_rad=1e-9, scale_error=0.02,
                                  yaw_rate_bias_dps=0.1)
    odo = sensors.odometry(straight_trajectory(10.0, 100.0), noise, np.random.default_rng(0))
    distance = np.hypot(odo["dx"], odo["dy"]).sum()
    assert distance == pytest.approx(1.02 * 10.0 * (odo["t1"].iloc[-1] - odo["t0"].iloc[0]), rel=1e-4)
    yaw = 2 * np.arctan2(odo["qz"], odo["qw"])
    assert yaw.sum() == pytest.approx(np.radians(0.1) * (odo["t1"].iloc[-1] - odo["t0"].iloc[0]), rel=1e-3)


def test_trajectory_follows_the_route_and_slows_in_turns(ci_config):
    city = city_from_config("tiny", ci_config)
    trajectory = drive(city, [(0, 0), (2, 0), (2, 1)], 12.0)
    assert len(trajectory.edges) == 3  # (0,0)-(1,0)-(2,0)-(2,1)
    v = trajectory.speed(trajectory.t)
    assert v.max() <= 12.0 + 1e-6 and v.min() < 8.0  # the turn at (2, 0)
    T = trajectory.poses(np.array([0.0, trajectory.duration]))
    start, end = city.nodes.iloc[city.node_index(0, 0)], city.nodes.iloc[city.node_index(2, 1)]
    assert np.hypot(T[0, 0, 3] - start.x, T[0, 1, 3] - start.y) < 6.0
    assert np.hypot(T[1, 0, 3] - end.x, T[1, 1, 3] - end.y) < 6.0


def test_signalised_crossings_add_a_light_for_each_direction_between_the_junctions(ci_config):
    import copy

    from scipy.spatial import cKDTree

    plain = city_from_config("tiny", ci_config)
    config = copy.deepcopy(ci_config)
    config["cities"]["tiny"]["traffic_lights"]["crossings_per_km"] = 20
    busy = city_from_config("tiny", config)
    lights = {name: c.objects[c.objects["kind"] == "traffic_light"] for name, c in (("plain", plain), ("busy", busy))}
    junction_lights = lights["plain"][["x", "y"]].to_numpy()
    added = lights["busy"][["x", "y"]].to_numpy()[len(junction_lights):]
    # the junctions' lights come first and are the same; the crossings add lights in pairs,
    # away from every junction (beyond its clear zone, less the sidewalk offset)
    np.testing.assert_array_equal(lights["busy"][["x", "y"]].to_numpy()[:len(junction_lights)], junction_lights)
    assert len(added) >= 4
    nodes = plain.nodes[["x", "y"]].to_numpy()
    clear = plain.params.junction_clear_m
    assert cKDTree(nodes).query(added)[0].min() > clear - plain.params.road_half_m - 1.0


def test_city_has_every_kind_and_upright_signs_facing_both_ways(ci_config):
    city = city_from_config("tiny", ci_config)
    kinds = set(city.objects["kind"])
    assert {"pole", "traffic_light", "sign", "tree_trunk", "bollard", "building", "parked_car", "moving_car"} <= kinds
    signs = city.objects[city.objects["kind"] == "sign"]
    assert set(signs["shape"]) == {"rectangle", "circle", "triangle"}
    poles = city.objects[city.objects["kind"] == "pole"]
    assert poles["radius"].between(0.04, 0.18).all() and poles["height"].between(0.5, 9.0).all()


def _simulate(ci_config, out: Path) -> Path:
    spec = ci_config["sequences"]["ci_a"]
    return simulate_sequence("ci_a", city_from_config("tiny", ci_config), [tuple(r) for r in spec["route"]],
                             spec["speed_mps"], Rig.from_config(ci_config["sensors"]), ci_config["seed"], out)


def test_same_seed_gives_byte_identical_drives(ci_config, tmp_path):
    a, b = _simulate(ci_config, tmp_path / "a"), _simulate(ci_config, tmp_path / "b")
    files = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    assert len(files) > 100
    assert files == sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    _, mismatch, errors = filecmp.cmpfiles(a, b, [str(f) for f in files], shallow=False)
    assert mismatch == [] and errors == []
    other = dict(ci_config, seed=ci_config["seed"] + 1)
    c = _simulate(other, tmp_path / "c")
    assert not filecmp.cmp(a / "lidar" / "000000.npz", c / "lidar" / "000000.npz", shallow=False)


def _tree(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_a_drive_simulated_in_parts_and_assembled_is_the_whole_runs_bytes(ci_config, tmp_path):
    from xdmap.drive.format import DriveError
    from xdmap.parallel import even_part
    from xdmap.sim.drive import Simulation, assemble_drive, simulate_part

    sim = Simulation.from_config("ci_a", city_from_config("tiny", ci_config), ci_config["sequences"]["ci_a"],
                                 ci_config["sensors"], ci_config["seed"])
    args = (sim,)
    whole = _tree(_simulate(ci_config, tmp_path / "whole"))
    parts = [simulate_part(*args, k, 3, tmp_path / f"part{k}") for k in range(3)]
    sizes = [len(list((p / "lidar").iterdir())) for p in parts]
    assert sizes == [len(even_part(range(sum(sizes)), k, 3)) for k in range(3)] and min(sizes) >= 18
    (parts[2] / ".snakemake_timestamp").write_text("")  # Snakemake's marker of a folder output: not a frame's
    assert _tree(assemble_drive(*args, parts[::-1], tmp_path / "assembled")) == whole  # any order of parts
    with pytest.raises(DriveError, match="frames 0..55 from the 2 parts.*19 missing, e.g. \\[0, 1, 2"):
        assemble_drive(*args, parts[1:], tmp_path / "short")
    with pytest.raises(DriveError, match="part0/part_frames.parquet: field 'frame': expected frames in no other part"):
        assemble_drive(*args, [parts[0], parts[0]], tmp_path / "twice")
    (parts[1] / "camera" / "000999.png").write_bytes(b"stray")
    with pytest.raises(DriveError, match="part1: field 'files'.*unlisted \\['camera/000999.png'\\]"):
        assemble_drive(*args, parts, tmp_path / "stray")
    assert not any(p.name in ("short", "twice", "stray") for p in tmp_path.iterdir())  # nothing half-written
    assert sorted(p.name for p in parts[0].iterdir()) == ["camera", "lidar", "part_frames.parquet", "truth"]


def test_trigger_times_keep_every_sweep_inside_the_drive(ci_config):
    rig = Rig.from_config(ci_config["sensors"])
    times = trigger_times(straight_trajectory(10.0, 3.0), rig)
    assert times[0] == pytest.approx(0.05) and times[-1] + 0.05 <= 3.0
    assert np.allclose(np.diff(times), 0.1)


def test_camera_casts_against_the_moving_cars_only_where_their_boxes_project(ci_config):
    """The rays cast again against the moving cars are those inside the boxes' projected
    bounds: the hits equal a cast of every ray, with cars in view, beside the camera and
    behind it."""
    city = city_from_config("tiny", ci_config)
    spec = ci_config["sequences"]["ci_a"]
    trajectory = drive(city, [tuple(r) for r in spec["route"]], spec["speed_mps"])
    scene = Scene(city, MovingCars.from_city(city, exclude=set())[0])
    rig = Rig.from_config(ci_config["sensors"])
    rays = rig.camera.pixel_rays()
    car_ids = set(scene.moving.ids.tolist())
    seen = 0
    for t in np.linspace(1.0, trajectory.duration - 1.0, 12):
        T_wc = trajectory.poses(np.array([t]))[0] @ rig.T_vehicle_camera
        dirs = rays @ T_wc[:3, :3].T
        culled = scene.cast_at(T_wc[:3, 3], dirs, t, 300.0, 1, may_meet_cars=lambda meshes: sensors.pixels_of_boxes(
            rig.camera, se3.inverse(T_wc), [v for _, v, _ in meshes]))
        full = scene.cast_at(T_wc[:3, 3], dirs, t, 300.0, 1)
        assert np.array_equal(culled.distance, full.distance) and np.array_equal(culled.object, full.object)
        assert np.array_equal(culled.normal, full.normal)
        seen += int(np.isin(full.object, list(car_ids)).sum())
    assert seen > 100  # cars were in view


def test_pixels_of_boxes_known_bounds():
    camera = PinholeCamera.from_hfov(320, 120, 90.0)
    box = np.array([[x, y, z] for x in (-1.0, 1.0) for y in (-0.5, 0.5) for z in (9.0, 11.0)])  # camera frame
    mask = sensors.pixels_of_boxes(camera, np.eye(4), [box])
    uv, _ = camera.project(box)
    rows, cols = np.nonzero(mask)
    assert cols.min() == np.floor(uv[:, 0].min()) - sensors.BOX_PAD_PX
    assert cols.max() == np.ceil(uv[:, 0].max()) + sensors.BOX_PAD_PX
    assert rows.min() == np.floor(uv[:, 1].min()) - sensors.BOX_PAD_PX
    assert not sensors.pixels_of_boxes(camera, np.eye(4), [box * [1, 1, -1]]).any()  # behind the camera
    assert sensors.pixels_of_boxes(camera, np.eye(4), [box - [0, 0, 10.0]]).all()  # across the image plane


@settings(max_examples=25, deadline=None)
@given(st.floats(30.0, 150.0), st.sampled_from([-1.0, 1.0]))
def test_the_car_turns_no_tighter_than_a_car_can(turn_deg, side):
    """A lane with a sharp corner (up to 150 deg) is driven on arcs of at least the car's minimum
    turning radius, with the steering ramped, to the lane's end, no further from the corner than
    an arc of that radius tangent to both legs (and 1 m of steering ramp)."""
    from scipy.spatial import cKDTree

    from xdmap.sim import polyline
    from xdmap.sim.trajectory import MIN_TURN_RADIUS_M, STEP_M, follow

    a = np.radians(turn_deg) * side
    leg = np.arange(0.0, 60.0, 2.0)[:, None]
    lane = np.vstack([np.c_[leg[:, 0] - 60.0, np.zeros(len(leg))], leg[1:] * [np.cos(a), np.sin(a)]])
    lane = polyline.resample(np.vstack([lane, 60.0 * np.array([[np.cos(a), np.sin(a)]])]), STEP_M)
    path = follow(lane)
    yaw = np.unwrap(np.arctan2(*np.diff(path, axis=0).T[::-1]))
    curvature = np.abs(np.diff(yaw)) / STEP_M
    assert curvature.max() <= 1.0 / MIN_TURN_RADIUS_M + 1e-9
    assert np.abs(np.diff(curvature)).max() <= STEP_M / (MIN_TURN_RADIUS_M * 3.0) + 1e-9  # the steering ramps
    assert np.hypot(*(path[-1] - lane[-1])) < 2 * STEP_M
    fillet = MIN_TURN_RADIUS_M * (1.0 / np.cos(np.radians(turn_deg) / 2.0) - 1.0)  # corner to a tangent arc of that radius
    assert cKDTree(lane).query(path)[0].max() < fillet + 1.0
    assert yaw[-1] - yaw[0] == pytest.approx(a, abs=np.radians(2.0))


def test_the_default_drives_turn_like_a_car():
    """Every route of the default config is driven at a turning radius of at least the car's and
    a yaw rate a car reaches (seq6's 118 deg junction corner once made a 0.42 m cusp at 135 deg/s,
    which broke the LiDAR odometry's deskew)."""
    from xdmap.config import load_config
    from xdmap.sim.trajectory import MIN_TURN_RADIUS_M

    config = load_config(Path(__file__).parents[1] / "config" / "config.yaml")
    cities = {}
    for name, spec in config["sequences"].items():
        city = cities.setdefault(spec["city"], city_from_config(spec["city"], config))
        trajectory = drive(city, [tuple(r) for r in spec["route"]], spec["speed_mps"])
        curvature = np.abs(np.gradient(trajectory.yaw, trajectory.s))
        yaw_rate = np.degrees(np.abs(np.gradient(trajectory.yaw, trajectory.t)))
        assert 1.0 / curvature.max() >= MIN_TURN_RADIUS_M * 0.99, name
        assert yaw_rate.max() < 40.0, name
