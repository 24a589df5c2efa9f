"""People tracking from scan points: clusters, association, velocity."""

from __future__ import annotations

import numpy as np
import pytest

from corridor_env.geometry import Scan
from planners.tracking import PeopleTracker, seen_through


def _person(cx, cy, n=6, r=0.2):
    """The robot-facing half of a 0.4 m person seen as ``n`` returns."""
    a = np.linspace(np.pi / 2, 3 * np.pi / 2, n)
    return np.column_stack([cx + r * np.cos(a), cy + r * np.sin(a)])


def test_a_walking_person_gets_its_velocity_from_successive_frames():
    tracker = PeopleTracker()
    wall = np.column_stack([np.linspace(0, 10, 60), np.full(60, 2.0)])  # long: not a person
    box = _person(3.0, -1.0)  # stands still
    for k in range(8):
        t = 0.1 * k
        tracks = tracker.update(np.vstack([_person(8.0 - 0.9 * t, 0.5 + 0.3 * t), wall, box]),
                                stamp=t, dt=0.1)
    assert len(tracks) == 2  # the wall is no one
    walking = max(tracks, key=lambda tr: np.hypot(*tr.velocity))
    standing = min(tracks, key=lambda tr: np.hypot(*tr.velocity))
    assert walking.velocity == pytest.approx((-0.9, 0.3), abs=0.05)
    assert np.hypot(*standing.velocity) < 0.05
    assert walking.predict(1.0) == pytest.approx((walking.position[0] - 0.9,
                                                  walking.position[1] + 0.3), abs=0.06)


def test_a_person_out_of_sight_coasts_then_is_dropped():
    tracker = PeopleTracker(coast=3)
    for k in range(5):
        tracker.update(_person(5.0 + 0.1 * k, 0.0), stamp=0.1 * k, dt=0.1)
    last = tracker.tracks[0]
    for k in range(3):
        (coasting,) = tracker.update(np.zeros((0, 2)), stamp=0.5 + 0.1 * k, dt=0.1)
        assert coasting.id == last.id and coasting.missed == k + 1
    assert tracker.update(np.zeros((0, 2)), stamp=0.9, dt=0.1) == []


def test_two_people_keep_their_identities_when_they_pass():
    tracker = PeopleTracker()
    for k in range(10):
        t = 0.1 * k
        tracks = tracker.update(np.vstack([_person(2.0 + t, 0.0), _person(6.0 - t, 1.5)]),
                                stamp=t, dt=0.1)
    by_id = sorted(tracks, key=lambda tr: tr.id)
    assert by_id[0].velocity[0] == pytest.approx(1.0, abs=0.05)
    assert by_id[1].velocity[0] == pytest.approx(-1.0, abs=0.05)


def test_seen_through_says_where_an_earlier_scan_saw_past():
    scan = Scan(ranges=np.full(181, 5.0), angle_min=-np.pi / 2, angle_increment=np.pi / 180)
    points = np.array([[3.0, 0.0],    # 2 m short of the wall that beam saw: moved in
                       [4.95, 0.0],   # on that wall, within the margin: no
                       [6.0, 0.0],    # behind it: no
                       [0.0, 3.0],    # 3 m to the left (the last beam): moved in
                       [-3.0, 0.0]])  # behind the scanner, outside its 180 deg: no
    assert seen_through(points, (0.0, 0.0, 0.0), scan, 0.1).tolist() == [
        True, False, False, True, False]
    # the same from a scanner at (1, 1) facing +y: only the point 2 m ahead of it
    assert seen_through(np.array([[1.0, 3.0], [1.0, 6.5]]), (1.0, 1.0, np.pi / 2), scan,
                        0.1).tolist() == [True, False]
    no_return = Scan(ranges=np.full(181, np.inf), angle_min=-np.pi / 2,
                     angle_increment=np.pi / 180)
    assert seen_through(np.array([[7.0, 0.0]]), (0.0, 0.0, 0.0), no_return, 0.1).tolist() == [True]


def test_only_returns_that_moved_in_start_a_track():
    tracker = PeopleTracker()
    face = _person(4.0, 1.0)
    tracker.update(face, stamp=0.0, dt=0.1, moved_in=np.zeros(len(face), dtype=bool))
    assert tracker.tracks == []  # a face come into view, where the beams ended before
    for k in range(4):
        person = _person(4.0 - 0.1 * k, 1.0)
        flags = np.zeros(len(person), dtype=bool)
        flags[:2 if k == 0 else 0] = True  # a third of it moved in at first, then none
        (track,) = tracker.update(person, stamp=0.1 * (k + 1), dt=0.1, moved_in=flags)
    assert track.seen == 4 and track.moved == 1  # it goes on, and counts the frames
    with pytest.raises(ValueError, match="moved_in"):
        tracker.update(face, stamp=1.0, dt=0.1, moved_in=np.zeros(2, dtype=bool))
    with pytest.raises(ValueError, match="birth_fraction"):
        PeopleTracker(birth_fraction=1.5)
