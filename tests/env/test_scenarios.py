"""The scenario library: every built-in loads, validation names file and field, sampling."""

import dataclasses
import math

import numpy as np
import pytest
import shapely

from corridor_env import certify, scenarios
from corridor_env.env import CorridorEnv
from corridor_env.geometry import Pose2D

REQUIRED = {"straight", "l_turn", "t_junction", "cluttered", "open_doors", "u_trap", "university"}
MINIMAL = {"corridor": [{"path": [[0, 0], [10, 0]], "width": 2.0}],
           "start": {"pose": [1, 0, 0]}, "goal": {"position": [9, 0]}}


def test_library_has_the_required_scenarios():
    assert REQUIRED <= set(scenarios.available())


@pytest.mark.parametrize("name", scenarios.available())
def test_every_scenario_runs_an_episode_start(name):
    env = CorridorEnv(scenario=name)
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    free = env.world.layout.free_space
    assert free.contains(shapely.Point(info["pose"].x, info["pose"].y))
    assert free.contains(shapely.Point(*env.world.goal))
    assert env.step([0.2, 0.2])[0]["scan"].shape == (181,)


def test_straight_corridor_is_30_by_2_m():
    s = scenarios.load("straight")
    assert s.bounds == (0.0, -1.0, 30.0, 1.0)
    assert s.free_space.area == pytest.approx(60.0)


def test_university_floor_is_about_60_by_40_m():
    xmin, ymin, xmax, ymax = scenarios.load("university").bounds
    assert 55 <= xmax - xmin <= 65 and 35 <= ymax - ymin <= 45


def test_u_trap_blocks_the_straight_line_from_start_to_goal():
    s = scenarios.load("u_trap")
    line = shapely.LineString([(s.start.x, s.start.y), s.goal])
    assert not s.free_space.contains(line)


def test_doors_open_gaps_into_rooms():
    s = scenarios.load("open_doors")
    assert isinstance(s.free_space, shapely.Polygon)  # rooms are connected to the corridor
    assert s.free_space.area > 60.0


def test_random_obstacles_and_movers_are_drawn_from_the_generator():
    s = scenarios.load("cluttered")
    a, b = s.sample(np.random.default_rng(1)), s.sample(np.random.default_rng(1))
    c = s.sample(np.random.default_rng(2))
    assert shapely.equals(a.walls, b.walls) and not shapely.equals(a.walls, c.walls)
    lo, hi = s.random_obstacles.count
    assert lo <= len(a.obstacles) <= hi
    for box in a.obstacles:
        assert s.free_space.contains(box)
    assert a.movers[0].phase == b.movers[0].phase != c.movers[0].phase
    nominal = s.sample(None)
    assert nominal.obstacles == () and nominal.start == s.start


def test_mover_walks_back_and_forth_along_its_path():
    m = scenarios.MoverSpec(((0.0, 0.0), (10.0, 0.0)), speed=1.0, size=0.4)
    assert m.position(3.0) == (3.0, 0.0)
    assert m.position(13.0) == (7.0, 0.0)
    assert m.position(20.0) == (0.0, 0.0)


@pytest.mark.parametrize(("change", "field"), [
    ({"corridor": [{"path": [[0, 0], [10, 0]], "width": -1}]}, "corridor[0].width"),
    ({"corridor": [{"path": [[0, 0]], "width": 2}]}, "corridor[0].path"),
    ({"corridor": [{"path": [[0, 0], [10, 0]], "width": 2, "colour": 1}]}, "corridor[0]"),
    ({"start": {"pose": [1, 0]}}, "start.pose"),
    ({"start": {"pose": [1, 5, 0]}}, "start"),
    ({"goal": {"position": ["a", 0]}}, "goal.position[0]"),
    ({"obstacle": [{"shape": "cone", "center": [5, 0]}]}, "obstacle[0].shape"),
    ({"room": [{"min": [5, 5], "max": [4, 6]}]}, "room[0].max"),
    ({"random_obstacles": {"count": [3, 1], "size": [0.3, 0.5], "region": [0, 0, 1, 1]}},
     "random_obstacles.count"),
    ({"mover": [{"path": [[1, 0], [1, 0]]}]}, "mover[0].path"),
    ({"lights": True}, "scenario"),
])
def test_bad_scenarios_name_the_file_and_field(tmp_path, change, field):
    import tomllib  # noqa: F401  (files are TOML; build them from dicts via a tiny writer)

    data = {**MINIMAL, **change}
    path = tmp_path / "bad.toml"
    path.write_text(_to_toml(data))
    with pytest.raises(ValueError) as err:
        scenarios.load(path)
    assert str(path) in str(err.value) and field in str(err.value)


def test_unreadable_and_invalid_toml_name_the_file(tmp_path):
    with pytest.raises(ValueError, match="missing.toml"):
        scenarios.load(tmp_path / "missing.toml")
    bad = tmp_path / "broken.toml"
    bad.write_text("corridor = [[[")
    with pytest.raises(ValueError, match="broken.toml: invalid TOML"):
        scenarios.load(bad)
    with pytest.raises(ValueError, match="unknown scenario"):
        scenarios.load("atlantis")


def test_a_scenario_file_round_trips_into_the_env(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text(_to_toml(MINIMAL))
    env = CorridorEnv(scenario=path)
    _, info = env.reset(seed=0)
    assert env.scenario.name == "mine" and info["distance_to_goal"] == pytest.approx(8.0)


def _to_toml(data):
    """Tiny TOML writer for the test's flat tables and arrays of tables."""
    def value(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return '"' + v + '"'
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return repr(v)

    lines = []
    for key, v in data.items():
        if isinstance(v, dict):
            lines.append(f"[{key}]")
            lines += [f"{k} = {value(x)}" for k, x in v.items()]
        elif isinstance(v, list) and v and isinstance(v[0], dict):
            for t in v:
                lines.append(f"[[{key}]]")
                lines += [f"{k} = {value(x)}" for k, x in t.items()]
        else:
            lines.insert(0, f"{key} = {value(v)}")
    return "\n".join(lines) + "\n"


# -- certification -------------------------------------------------------------------------

NARROW = {"corridor": [{"path": [[0, 0], [10, 0]], "width": 0.7}],
          "start": {"pose": [1, 0, 0], "jitter": [0.2, 0.0, 0.0]}, "goal": {"position": [9, 0]}}


def _raster_connected(layout, clearance, res=0.05):
    """An independent check on a raster: the cells at least ``clearance`` [m] from the
    walls (scipy's distance transform) hold one 8-connected piece that comes within the
    turning radius of both the start and the goal."""
    from scipy import ndimage

    xmin, ymin, xmax, ymax = layout.free_space.bounds
    xs, ys = np.meshgrid(np.arange(xmin, xmax, res) + res / 2, np.arange(ymin, ymax, res) + res / 2)
    free = shapely.contains_xy(layout.free_space, xs, ys)
    ok = ndimage.distance_transform_edt(np.pad(free, 1))[1:-1, 1:-1] * res >= clearance
    labels, _ = ndimage.label(ok, structure=np.ones((3, 3)))

    def near(x, y):
        disc = np.hypot(xs - x, ys - y) <= certify.DEFAULT_TURNING_RADIUS
        return set(labels[disc & ok].tolist())

    return bool(near(layout.start.x, layout.start.y) & near(*layout.goal))


@pytest.mark.parametrize("name", scenarios.available())
def test_every_drawn_layout_is_certified_solvable(name):
    s = scenarios.load(name)
    for seed in range(3):
        layout = s.sample(np.random.default_rng(seed))
        assert layout.certified and layout.redraws >= 0
        assert _raster_connected(layout, certify.DEFAULT_TURNING_RADIUS - 0.1)


@pytest.mark.parametrize("name", scenarios.available())
def test_drawn_ends_lie_in_free_space_and_certify_agrees_with_every_kept_draw(name):
    # `sample` skips the checks that its jitter boxes settle once per scenario; the full
    # checks must agree with every draw it keeps
    s = scenarios.load(name)
    radius, half_width = certify.DEFAULT_TURNING_RADIUS, certify.DEFAULT_HALF_WIDTH
    for seed in range(20):
        layout = s.sample(np.random.default_rng(seed))
        ends = (layout.start.x, layout.start.y), layout.goal
        assert shapely.contains_xy(s.free_space, *np.transpose(ends)).all()
        assert certify.certify(layout.free_space, *ends, layout.movers, radius,
                               half_width).solvable


def test_a_jitter_box_leaving_free_space_keeps_the_per_draw_check():
    s = scenarios.load("straight")  # 2 m wide: a start drawn 3 m off the axis is in a wall
    wide = dataclasses.replace(s, start_jitter=(0.5, 3.0, 0.2))
    assert s._draws_free and not wide._draws_free
    outcomes = set()
    for seed in range(20):
        try:
            wide.sample(np.random.default_rng(seed))
            outcomes.add("kept")
        except ValueError as exc:
            assert "is not in free space" in str(exc)
            outcomes.add("rejected")
    assert outcomes == {"kept", "rejected"}


def test_ends_in_separate_pieces_of_the_eroded_space_are_certified_per_draw():
    # two rooms joined by a door too narrow for the turning disc: each jitter box lies
    # in one piece of the eroded space, but not in the same one
    rooms = {"room": [{"min": [0, -2], "max": [4, 2]}, {"min": [4.6, -2], "max": [8.6, 2]}],
             "door": [{"min": [3.9, -0.3], "max": [4.7, 0.3]}],
             "start": {"pose": [1, 0, 0], "jitter": [0.3, 0.3, 0.1]},
             "goal": {"position": [7.6, 0], "jitter": [0.3, 0.3]}}
    s = scenarios.from_mapping(rooms, "rooms.toml")
    assert s._draws_free
    assert not s._ends_connected(certify.DEFAULT_TURNING_RADIUS, certify.DEFAULT_HALF_WIDTH)
    with pytest.raises(ValueError, match=r"rooms\.toml: no solvable episode"):
        s.sample(np.random.default_rng(0))


def test_unsolvable_clutter_is_redrawn_and_counted():
    s = scenarios.load("cluttered")
    rng_seeds = [seed for seed in range(40)
                 if s.sample(np.random.default_rng(seed)).redraws > 0]
    assert rng_seeds, "some cluttered draws close the corridor for the 0.39 m turning disc"
    seed = rng_seeds[0]
    raw = s._draw(np.random.default_rng(seed), None, None)  # the first, rejected draw
    r = certify.DEFAULT_TURNING_RADIUS
    assert not certify.certify(raw.free_space, (raw.start.x, raw.start.y), raw.goal,
                               raw.movers, r).solvable
    assert not _raster_connected(raw, r + 0.1)
    kept = s.sample(np.random.default_rng(seed))
    assert kept.certified and _raster_connected(kept, r - 0.1)
    assert kept == s.sample(np.random.default_rng(seed))  # determinism


def test_a_too_narrow_scenario_file_is_rejected_naming_the_file(tmp_path):
    path = tmp_path / "narrow.toml"
    path.write_text(_to_toml(NARROW))
    s = scenarios.load(path)  # the robot's 0.5 m box fits the 0.7 m corridor ...
    with pytest.raises(ValueError, match=r"narrow\.toml: no solvable episode in 51 draw\(s\).*"
                                         r"turning radius"):
        s.sample(np.random.default_rng(0))  # ... but its 0.78 m turning disc does not
    with pytest.raises(ValueError, match="narrow.toml"):
        CorridorEnv(scenario=path).reset(seed=0)
    assert not s.sample(np.random.default_rng(0), check=False).certified


def test_a_person_walking_a_single_lane_blocks_it_permanently():
    lane = {"corridor": [{"path": [[0, 0], [10, 0]], "width": 1.4}],
            "start": {"pose": [1, 0, 0]}, "goal": {"position": [9, 0]}}
    walking = scenarios.from_mapping({**lane, "mover": [{"path": [[2, 0], [8, 0]]}]}, "lane.toml")
    with pytest.raises(ValueError, match="lane.toml.*mover\\[0\\] blocks the only passage along"):
        walking.sample(None)
    crossing = scenarios.from_mapping(
        {**lane, "room": [{"min": [4, 0], "max": [6, 3]}],
         "mover": [{"path": [[5, -0.2], [5, 2.5]]}]}, "door.toml")
    assert crossing.sample(None).certified  # it blocks only while in the lane
    standing = scenarios.from_mapping(
        {**lane, "mover": [{"path": [[2, 0], [8, 0]], "speed": 0.0, "phase": 2.0}]}, "stand.toml")
    with pytest.raises(ValueError, match="where it stands"):
        standing.sample(None)


def test_laser_mounts_are_read_from_the_file():
    assert scenarios.from_mapping(MINIMAL).lasers == scenarios.DEFAULT_LASERS
    two = scenarios.from_mapping({**MINIMAL, "laser": [{"mount": [0.25, 0, 0]},
                                                      {"mount": [-0.25, 0, math.pi]}]})
    assert two.lasers == (Pose2D(0.25, 0, 0), Pose2D(-0.25, 0, math.pi))
    with pytest.raises(ValueError, match="laser\\[0\\].mount"):
        scenarios.from_mapping({**MINIMAL, "laser": [{"mount": [0.25, 0]}]}, "m.toml")
