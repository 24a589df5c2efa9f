"""A simulator-free benchmark task: dead reckoning with seeded wheel-odometry noise.

The robot drives a scripted path (straight, then a constant-rate turn); the odometry
increments carry a scale error and Gaussian noise drawn from a generator seeded by the
config, and are integrated one by one with `Pose2D.compose`, as a wheel-odometry
localizer does. The run is scored with `benchmarks.metrics`. It exercises the sweep
machinery (records, resume, backends, ``--check``) in seconds without the simulator,
and shows how drift grows with the odometry noise.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from benchmarks.metrics import timing_stats, trajectory_metrics
from corridor_env.geometry import Pose2D

__all__ = ["dead_reckoning_task"]


def dead_reckoning_task(config: dict[str, Any], root: str) -> dict[str, Any]:
    """Config: ``seed``, ``steps``, ``step_m`` [m], ``turn_rad`` [rad per step after half
    way], ``scale_error`` (relative), ``noise_m`` [m] and ``noise_rad`` [rad] per step."""
    steps = int(config["steps"])
    if steps < 2:
        raise ValueError(f"steps must be >= 2, got {steps}")
    rng = np.random.default_rng(int(config["seed"]))
    step_m, turn = float(config["step_m"]), float(config["turn_rad"])
    scale = 1.0 + float(config["scale_error"])
    noise = rng.normal(size=(steps, 3)) * [config["noise_m"], config["noise_m"],
                                           config["noise_rad"]]
    truth, estimate = [Pose2D()], [Pose2D()]
    update_s = np.empty(steps)
    for k in range(steps):
        delta = Pose2D(step_m, 0.0, turn if k >= steps // 2 else 0.0)
        measured = Pose2D(scale * delta.x + noise[k, 0], noise[k, 1], delta.theta + noise[k, 2])
        start = time.perf_counter()
        estimate.append(estimate[-1].compose(measured))
        update_s[k] = time.perf_counter() - start
        truth.append(truth[-1].compose(delta))
    est = np.array([p.as_array() for p in estimate])
    true = np.array([p.as_array() for p in truth])
    metrics = trajectory_metrics(est, true, np.ones(steps, dtype=bool))
    return {**metrics, "final_pose": est[-1].tolist(), "timing": timing_stats(update_s)}
