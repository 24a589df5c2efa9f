"""The Localizer contract enforced by the base class, on a minimal subclass."""

import math
from dataclasses import dataclass

import numpy as np
import pytest

from corridor_env.config import require_positive
from corridor_env.geometry import Pose2D, Scan
from localizers.base import Estimate, Localizer


@dataclass(frozen=True)
class _Params:
    gain: float = 1.0

    def __post_init__(self):
        require_positive(self, "gain")


class _Forward(Localizer):
    """Moves 1 m forward per informative scan; carries forward when all beams are invalid."""

    name = "forward"
    Params = _Params

    def _reset(self, scan, pose):
        self.resets = getattr(self, "resets", 0) + 1

    def _update(self, scan, odom):
        if not scan.valid.any():
            return self.carry_forward(odom, "no valid beams")
        return Estimate(pose=self.pose.compose(Pose2D(self.params.gain, 0, 0)))


def _scan(n=181, value=2.0):
    return Scan(ranges=np.full(n, value), angle_min=-math.pi / 2, angle_increment=math.pi / 180)


def test_update_before_reset_raises():
    with pytest.raises(RuntimeError, match="before reset"):
        _Forward().update(_scan())


def test_params_are_built_and_validated():
    assert _Forward(gain=2.0).params.gain == 2.0
    with pytest.raises(ValueError, match="gain must be > 0"):
        _Forward(gain=0.0)
    with pytest.raises(ValueError, match="no field"):
        _Forward(speed=1.0)


def test_update_composes_and_times():
    loc = _Forward()
    loc.reset(_scan(), Pose2D(1, 1, math.pi / 2))
    est = loc.update(_scan())
    assert est.ok and est.pose.is_close(Pose2D(1, 2, math.pi / 2))
    assert est.elapsed_s > 0.0
    assert loc.pose is est.pose


def test_carry_forward_uses_odometry():
    loc = _Forward()
    loc.reset(_scan(), Pose2D())
    est = loc.update(_scan(value=np.inf), odom=Pose2D(0.5, 0.0, 0.1))
    assert not est.ok and est.reason == "no valid beams"
    assert est.pose.is_close(Pose2D(0.5, 0.0, 0.1))
    est = loc.update(_scan(value=np.nan))
    assert est.pose.is_close(Pose2D(0.5, 0.0, 0.1))


@pytest.mark.parametrize(
    "scan, odom, match",
    [
        (_scan(n=180), None, "geometry changed"),
        ("not a scan", None, "needs a Scan"),
        (_scan(), (0.1, 0, 0), "odom must be a Pose2D"),
    ],
)
def test_malformed_input_raises_value_error(scan, odom, match):
    loc = _Forward()
    loc.reset(_scan(), Pose2D())
    with pytest.raises(ValueError, match=match):
        loc.update(scan, odom=odom)
