"""People tracking from scan points: clusters, association, velocity."""

from __future__ import annotations

import numpy as np
import pytest

from planners.tracking import PeopleTracker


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
