"""The odometry and ICP baselines: exact integration, known transforms, robustness."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import localizers
from benchmarks.real_data import replay_localizer
from benchmarks.relations import score_relations
from corridor_env.geometry import Pose2D, Scan
from hardware.logs import read_carmen, read_relations
from localizers.icp_core import _all_above, _nearest, _reach, build_grid, scan_normals

ICP_CONFIGS = [
    {},
    {"submap_scans": 5, "keyframe_distance_m": 0.1, "keyframe_angle_rad": 0.05},
    {"reference": "map", "keyframe_distance_m": 0.1, "keyframe_angle_rad": 0.05},
    {"submap_scans": 20, "keyframe_distance_m": 0.1, "keyframe_angle_rad": 0.05,
     "reference_spacing_m": 0.02},
]

increments = st.builds(Pose2D, st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.floats(-3.0, 3.0))


def _empty_scan(n: int = 181, value: float = math.inf) -> Scan:
    return Scan(ranges=np.full(n, value), angle_min=-math.pi / 2, angle_increment=math.pi / 180)


@given(st.lists(increments, min_size=1, max_size=30))
def test_odometry_integrates_exactly(steps):
    loc = localizers.make("odometry")
    start = Pose2D(1.0, -2.0, 0.3)
    scan = _empty_scan()
    loc.reset(scan, start)
    expected = start
    for d in steps:
        expected = expected.compose(d)
        est = loc.update(scan, d)
        assert est.ok and est.pose == expected


def test_odometry_without_increment_says_so():
    loc = localizers.make("odometry")
    loc.reset(_empty_scan(), Pose2D(1, 2, 3))
    est = loc.update(_empty_scan())
    assert not est.ok and "no odometry" in est.reason and est.pose == Pose2D(1, 2, 3)
    with pytest.raises(ValueError, match="no field"):
        localizers.make("odometry", gain=2)


@pytest.mark.parametrize("params", ICP_CONFIGS)
@given(dx=st.floats(-0.3, 0.3), dy=st.floats(-0.3, 0.3), dth=st.floats(-0.2, 0.2),
       ex=st.floats(-0.05, 0.05), eth=st.floats(-0.05, 0.05))
def test_icp_recovers_a_known_transform(params, ray_cast, room, dx, dy, dth, ex, eth):
    start = Pose2D(0.5, -0.4, 0.2)
    motion = Pose2D(dx, dy, dth)
    truth = start.compose(motion)
    loc = localizers.make("icp", **params)
    loc.reset(ray_cast(room, start), start)
    odom = Pose2D(dx + ex, dy - ex, dth + eth)  # a wrong increment: the scan must correct it
    est = loc.update(ray_cast(room, truth), odom)
    assert est.ok, est.reason
    assert est.pose.distance_to(truth) < 5e-3
    assert abs(est.pose.theta - truth.theta) < math.radians(0.2)


def test_icp_tracks_a_run_without_odometry(ray_cast, room):
    loc = localizers.make("icp", submap_scans=10, keyframe_distance_m=0.1)
    pose = Pose2D(-1.0, -1.0, 0.0)
    loc.reset(ray_cast(room, pose), pose)
    for k in range(40):
        pose = pose.compose(Pose2D(0.1, 0.0, 0.04 if k >= 20 else 0.0))
        est = loc.update(ray_cast(room, pose))
        assert est.ok, est.reason
    assert est.pose.distance_to(pose) < 1e-2 and abs(est.pose.theta - pose.theta) < 2e-3


def test_icp_is_deterministic(ray_cast, room):
    def run() -> list[Pose2D]:
        loc = localizers.make("icp", reference="map", keyframe_distance_m=0.05)
        pose = Pose2D()
        loc.reset(ray_cast(room, pose), pose)
        out = []
        for _ in range(10):
            pose = pose.compose(Pose2D(0.08, 0.01, 0.03))
            out.append(loc.update(ray_cast(room, pose), Pose2D(0.07, 0.0, 0.02)).pose)
        return out

    assert run() == run()


@pytest.mark.parametrize("params", ICP_CONFIGS)
def test_icp_uninformative_scans_are_ok_false_never_raise(params, ray_cast, room):
    loc = localizers.make("icp", **params)
    loc.reset(ray_cast(room, Pose2D()), Pose2D())
    odom = Pose2D(0.1, 0.0, 0.05)
    for bad, words in ((_empty_scan(), "valid beams"), (_empty_scan(value=math.nan), "valid beams"),
                       (_empty_scan(value=-math.inf), "valid beams")):
        before = loc.pose
        est = loc.update(bad, odom)
        assert not est.ok and words in est.reason
        assert est.pose == before.compose(odom)
    # half the beams NaN: still enough to match
    ranges = np.array(ray_cast(room, loc.pose).ranges)
    ranges[::2] = np.nan
    est = loc.update(ray_cast(room, loc.pose).replace(ranges=ranges), Pose2D())
    assert est.ok, est.reason
    with pytest.raises(ValueError, match="geometry changed"):
        loc.update(_empty_scan(n=180), odom)


def test_icp_one_wall_leaves_the_along_wall_direction_to_odometry(ray_cast):
    wall = np.array([[-60.0, 2.0, 60.0, 2.0]])
    loc = localizers.make("icp")
    loc.reset(ray_cast(wall, Pose2D()), Pose2D())
    truth = Pose2D(0.3, 0.2, 0.05)
    odom = Pose2D(0.25, 0.15, 0.02)
    est = loc.update(ray_cast(wall, truth), odom)
    assert est.ok and est.unobservable == ("x",)
    assert est.pose.y == pytest.approx(truth.y, abs=5e-3)
    assert est.pose.theta == pytest.approx(truth.theta, abs=2e-3)
    # the along-wall direction is the odometry prediction alone, not a blend with the scan
    assert est.pose.x == pytest.approx(odom.x, abs=1e-6)


def test_icp_parameters_are_validated():
    for bad, field in (({"submap_scans": 0}, "submap_scans"), ({"kernel_m": -1}, "kernel_m"),
                       ({"reference": "graph"}, "reference"),
                       ({"gate_start_m": 0.1, "gate_end_m": 0.2}, "gate_end_m")):
        with pytest.raises(ValueError, match=field):
            localizers.make("icp", **bad)


@pytest.mark.parametrize("params", ICP_CONFIGS)
def test_icp_on_intel_excerpt_agrees_with_ground_truth(params, excerpt_log, excerpt_relations):
    log = read_carmen(excerpt_log)
    rel = read_relations(excerpt_relations)
    poses, ok, _, _ = replay_localizer(localizers.make("icp", **params), log.laser,
                                    log.laser.odom_pose)
    score = score_relations(log.laser.stamp, poses, rel)
    odometry = score_relations(log.laser.stamp, log.laser.odom_pose, rel)
    assert ok.all()
    assert score.trans.mean < 0.025 and score.trans.max < 0.05
    assert score.rot_deg.mean < 0.4 < odometry.rot_deg.mean  # odometry: 1.29 deg


def test_icp_move_frame_maps_pose_and_reference(ray_cast, room):
    loc = localizers.make("icp", submap_scans=3, keyframe_distance_m=0.05)
    start = Pose2D(0.5, 0.0, 0.1)
    loc.reset(ray_cast(room, start), start)
    shift = Pose2D(10.0, -4.0, 1.0)  # new world <- old world
    loc.move_frame(shift)
    assert loc.pose.is_close(shift.compose(start))
    truth = start.compose(Pose2D(0.2, 0.05, 0.03))
    est = loc.update(ray_cast(room, truth), Pose2D(0.2, 0.05, 0.03))
    assert est.ok and est.pose.distance_to(shift.compose(truth)) < 5e-3


def test_icp_restarts_its_reference_after_repeated_failures(ray_cast, room):
    loc = localizers.make("icp", max_failures=2)
    loc.reset(ray_cast(room, Pose2D()), Pose2D())
    elsewhere = room * 2.0  # a room twice as large: nothing lines up with the reference
    odom = Pose2D(0.05, 0.0, 0.0)
    pose = Pose2D()
    reasons = []
    for _ in range(4):
        pose = pose.compose(odom)
        est = loc.update(ray_cast(elsewhere, pose), odom)
        reasons.append(est.reason)
    assert "matched only" in reasons[0] and "matched only" in reasons[1]
    assert est.ok  # the reference restarted at the second failure: tracking resumed


@pytest.mark.parametrize("name", ["icp", "icp_graph"])
@given(mx=st.floats(-0.3, 0.3), my=st.floats(-0.2, 0.2), mth=st.floats(-0.3, 0.3))
def test_icp_with_a_laser_mount_tracks_the_robot(name, ray_cast, room, mx, my, mth):
    """Scans from a scanner at ``mount`` on the robot, robot odometry: the estimates are
    the robot's poses, the same as running in the scanner's frame without a mount."""
    mount = Pose2D(mx, my, mth)
    robot = localizers.make(name, laser_mount=(mx, my, mth))
    sensor = localizers.make(name)
    pose = Pose2D(-1.0, -1.2, 0.1)
    robot.reset(ray_cast(room, pose.compose(mount)), pose)
    sensor.reset(ray_cast(room, pose.compose(mount)), pose.compose(mount))
    step = Pose2D(0.08, 0.0, 0.05)
    odom = Pose2D(0.085, 0.005, 0.045)  # a slightly wrong increment
    for _ in range(8):
        pose = pose.compose(step)
        scan = ray_cast(room, pose.compose(mount))
        a = robot.update(scan, odom)
        b = sensor.update(scan, mount.inverse().compose(odom).compose(mount))
        assert a.ok and b.ok
        assert a.pose.compose(mount).is_close(b.pose, atol=1e-4)
    assert a.pose.distance_to(pose) < 5e-3 and abs(a.pose.theta - pose.theta) < 2e-3
    with pytest.raises(ValueError, match="laser_mount"):
        localizers.make(name, laser_mount="front")


@pytest.mark.parametrize("seed", range(5))
def test_scan_normals_average_out_per_beam_range_offsets(seed):
    """A wall 1 m to the left seen with the LMS 200's +/-4 cm per-beam offsets: fits
    reaching ``normal_radius_m`` give normals close to the wall's, so the wall says
    almost nothing about the along-wall direction; seven-beam fits tilt far more."""
    angles = -math.pi / 2 + np.arange(181) * math.pi / 180
    angles = angles[angles > 0.15]
    rng = np.random.default_rng(seed)
    r = 1.0 / np.sin(angles) + rng.uniform(-0.04, 0.04, angles.size)
    points = np.column_stack((r * np.cos(angles), r * np.sin(angles)))

    def along_wall_information(radius: float) -> tuple[float, float, int]:
        normals, ok = scan_normals(points, 3, radius, 0.25, 0.1)
        assert np.all(normals[ok, 1] < 0)  # towards the sensor
        nx, ny = normals[ok, 0], normals[ok, 1]
        return float(np.sum(nx**2) / np.sum(ny**2)), float(np.abs(nx).max()), int(ok.sum())

    wide, wide_max, wide_n = along_wall_information(0.3)
    narrow, _, narrow_n = along_wall_information(0.0)
    assert wide < 0.005 and wide_max < 0.2 and wide_n > 0.8 * angles.size
    assert wide < 0.5 * narrow and wide_n > narrow_n


def test_a_thinned_reference_keeps_the_newest_point_per_cell(ray_cast, room):
    loc = localizers.make("icp", submap_scans=20, keyframe_distance_m=0.05,
                          reference_spacing_m=0.05)
    full = localizers.make("icp", submap_scans=20, keyframe_distance_m=0.05)
    pose = Pose2D(-0.5, 0.2, 0.1)
    for est in (loc, full):
        est.reset(ray_cast(room, pose), pose)
    for _ in range(8):
        pose = pose.compose(Pose2D(0.06, 0.0, 0.02))
        scan = ray_cast(room, pose)
        assert loc.update(scan).pose.distance_to(pose) < 1e-2  # no odometry: ICP alone
        full.update(scan)
    cells = np.floor(loc._ref / 0.05).astype(int)
    assert len({tuple(c) for c in cells}) == len(cells)  # one point per cell
    assert len(cells) < len(full._ref) / 3  # eight overlapping keyframes thinned
    newest = loc._pieces[-1][0]  # the last keyframe's point holds each cell it reaches
    kept = {tuple(c): q for c, q in zip(cells, loc._ref, strict=True)}
    newest_set = {tuple(q) for q in newest}
    assert all(tuple(kept[tuple(c)]) in newest_set
               for c in np.floor(newest / 0.05).astype(int))


def test_ring_search_finds_the_first_of_the_nearest_points_as_a_full_scan_would():
    """Whatever the seed (any point of the reference) and with a limit, the pruned ring
    search returns the full scan's answer: the first of the nearest points in (column,
    row, point) order; with a limit, that answer whenever it lies within the limit."""
    rng = np.random.default_rng(3)

    def scan_all(q, ref, meta, start, order, reach):
        min_x, min_y, cell, nx, ny = meta[0], meta[1], meta[2], int(meta[3]), int(meta[4])
        cx, cy = math.floor((q[0] - min_x) / cell), math.floor((q[1] - min_y) / cell)
        best, best_d2 = -1, np.inf
        for ix in range(max(cx - reach, 0), min(cx + reach + 1, nx)):
            for iy in range(max(cy - reach, 0), min(cy + reach + 1, ny)):
                c = ix * ny + iy
                for j in order[start[c]:start[c + 1]]:
                    d2 = float(np.sum((ref[j] - q) ** 2))
                    if d2 < best_d2:
                        best, best_d2 = j, d2
        return best, best_d2

    for _ in range(12):
        ref = rng.normal(size=(int(rng.integers(5, 300)), 2)) * rng.uniform(0.2, 4.0)
        ref = np.vstack([np.round(ref, 1), ref[:8]])  # exact duplicates and ties
        meta, start, order = build_grid(ref, float(rng.uniform(0.05, 0.4)))
        ordered = ref[order]
        place = np.argsort(order)  # where each point of ref lies in ordered
        min_x, min_y, cell = meta[:3]
        for q in rng.normal(size=(150, 2)) * 5:
            for gate in (0.1, 0.6, 2.0):
                reach = _reach(meta, gate)
                want, want_d2 = scan_all(q, ref, meta, start, order, reach)
                k, d2, ix, iy = _nearest(q[0], q[1], ordered, meta, start, reach)
                assert (order[k] if k >= 0 else -1) == want and d2 == want_d2
                if k >= 0:  # the cell returned is the point's
                    assert (ix, iy) == (int((ordered[k, 0] - min_x) / cell),
                                        int((ordered[k, 1] - min_y) / cell))
                j = int(rng.integers(ref.shape[0]))  # any point as the seed
                seed = (place[j], int((ref[j, 0] - min_x) / cell),
                        int((ref[j, 1] - min_y) / cell))
                k, d2, _, _ = _nearest(q[0], q[1], ordered, meta, start, reach, np.inf, *seed)
                assert (order[k] if k >= 0 else -1) == want
                k, d2, _, _ = _nearest(q[0], q[1], ordered, meta, start, reach, gate**2, *seed)
                if want_d2 <= gate**2:
                    assert order[k] == want and d2 == want_d2
                else:
                    assert k < 0 or d2 > gate**2


def test_the_eigenvalue_floor_test_agrees_with_eigh_and_says_true_only_when_proven():
    """`_all_above` (which lets `icp_solve` skip the eigendecomposition) never says True
    when an eigenvalue is at or below the floor, and says True once the smallest is above
    it by more than its margin, on random symmetric matrices of an ICP information's
    scale."""
    rng = np.random.default_rng(11)
    floor = 1e3
    for _ in range(2000):
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        values = np.sort(10.0 ** rng.uniform(1.0, 8.0, 3))
        values[0] = floor * rng.choice([0.5, 0.999, 1.0, 1.001, 1.1, 10.0])
        h = (q * values) @ q.T
        h = 0.5 * (h + h.T)
        smallest = np.linalg.eigh(h)[0][0]
        proven = _all_above(h, floor)
        if proven:
            assert smallest > floor
        if smallest > floor + 2e-9 * np.trace(h):  # above the floor by twice its margin
            assert proven
