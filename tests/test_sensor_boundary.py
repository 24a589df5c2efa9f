"""The sensor boundary: plain types without the simulation, registration in either import
order, laser sources through the registry, and a required mount on every laser source."""

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import hardware
from corridor_env.geometry import Pose2D
from corridor_env.laser_source import LASERS, LaserSource, ScanGeometry, resolve_laser

EXCERPT = Path(__file__).resolve().parent / "data" / "intel_excerpt.clf"


def _run(code: str) -> str:
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


def test_core_packages_load_neither_gymnasium_nor_pymunk():
    loaded = _run("""
        import sys
        import localizers, planners, hardware
        import corridor_env, corridor_env.types
        from hardware.logs import LogLaser
        print(sorted(m for m in ("gymnasium", "pymunk", "numba") if m in sys.modules))
    """)
    assert loaded == "[]"


@pytest.mark.parametrize("order", ["corridor_env, gymnasium", "gymnasium, corridor_env"])
def test_import_registers_the_env_in_either_order(order):
    shapes = _run(f"""
        import {order}
        import gymnasium as gym
        env = gym.make("corridor_env/Corridor-v0")
        obs, _ = env.reset(seed=0)
        venv = gym.make_vec("corridor_env/Corridor-v0", num_envs=2)
        vobs, _ = venv.reset(seed=0)
        print(obs["scan"].shape, vobs["scan"].shape)
    """)
    assert shapes == "(181,) (2, 181)"


def test_lms200_is_registered_by_hardware_through_the_entry_point():
    assert "lms200" in LASERS.available()
    assert LASERS.get("lms200") is hardware.SerialLaser


class _FakeLaser:
    """A plugin-style laser source made from a target string and a mount."""

    def __init__(self, target, *, mount):
        self.target, self.mount = target, mount
        self.geometry = ScanGeometry(n_beams=5)

    def measure(self, world, pose, stamp, rng):
        raise NotImplementedError

    def close(self):
        pass


def test_string_specs_resolve_through_the_registry_at_the_given_mount():
    LASERS.register("fake_sensor_boundary", _FakeLaser)
    laser = resolve_laser("fake_sensor_boundary:abc", Pose2D(0.3, 0.1, 0.2))
    assert isinstance(laser, LaserSource)
    assert laser.target == "abc" and laser.mount == Pose2D(0.3, 0.1, 0.2)
    with pytest.raises(ValueError, match="unknown laser source 'nope'.*lms200"):
        resolve_laser("nope:/dev/x", Pose2D())
    with pytest.raises(ValueError, match="'<name>:<target>'"):
        resolve_laser("lms200", Pose2D())


def test_a_laser_without_a_mount_is_refused():
    class NoMount:
        geometry = ScanGeometry()

        def measure(self, world, pose, stamp, rng):
            return None

        def close(self):
            pass

    with pytest.raises(ValueError, match="lacks mount"):
        resolve_laser(NoMount(), Pose2D())
    bad = NoMount()
    bad.mount = (0.1, 0.0, 0.0)
    with pytest.raises(ValueError, match="mount must be a Pose2D"):
        resolve_laser(bad, Pose2D())


def test_hardware_laser_sources_require_a_mount():
    from hardware.logs import LogLaser

    with pytest.raises(TypeError, match="mount"):
        hardware.SerialLaser("socket://127.0.0.1:9")  # refused before any port is opened
    with pytest.raises(TypeError, match="mount"):
        LogLaser(EXCERPT)
    with pytest.raises(ValueError, match="SerialLaser needs mount"):
        hardware.SerialLaser("socket://127.0.0.1:9", mount="front")
    laser = LogLaser(EXCERPT, mount=(0.1, 0.0, 0.0))
    assert laser.mount == Pose2D(0.1, 0.0, 0.0)
    assert np.isfinite(laser.measure(None, Pose2D(), 0.0, np.random.default_rng(0)).range_max)


def test_lms_constants_are_defined_once():
    from corridor_env import lms200_model, lms200_spec
    from hardware.lms200 import protocol

    assert protocol.REVOLUTION_S is lms200_spec.REVOLUTION_S is lms200_model.REVOLUTION_S
    assert protocol.VARIANTS == {(a, round(r * 100)) for a, r in lms200_spec.VARIANTS}
