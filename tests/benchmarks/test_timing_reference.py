"""Timing verdicts as ratios to an in-run reference: the verdict follows the load-free
times, so a busy machine does not turn a yes into a no."""

from __future__ import annotations

import math

import numpy as np
import pytest

from benchmarks.localizer_report import P99_TARGET_S, UPDATE_TARGETS_S, timing_rows
from benchmarks.report import ReferenceClock, reference_clock, reference_work


def runs_with(update_s: float) -> list[dict]:
    return [{"config": {"localizer": "split_merge"},
             "timing": {"update_s": np.full(50, update_s)}}]


def test_verdict_divides_out_the_contention():
    slow = 4.0 * UPDATE_TARGETS_S["split_merge"] * 0.9  # 4x over target on a 4x busy machine
    raw = timing_rows(runs_with(slow), ["split_merge"])[0]
    assert raw["meets"] == "NO" and raw["ratio"] is None
    busy = ReferenceClock(wall_s=0.8e-3, wall_p99_s=4e-3, cpu_s=0.2e-3, cpu_p99_s=0.4e-3,
                          samples=5, load=8.0, cpus=2)
    row = timing_rows(runs_with(slow), ["split_merge"], busy)[0]
    assert busy.contention == pytest.approx(4.0)
    assert row["free_median_s"] == pytest.approx(slow / 4.0)
    assert row["ratio"] == pytest.approx(slow / 0.8e-3)
    assert row["meets"] == "yes" and row["p99_target_s"] == P99_TARGET_S
    assert row["free_p99_s"] == pytest.approx(slow / 10.0)
    assert "(x4.00)" in busy.note() and "load average 8.0" in busy.note()


def test_reference_clock_samples_during_the_block():
    with reference_clock(period_s=0.01, min_bursts=2) as clock:
        assert math.isnan(clock.wall_s)
    assert clock.samples >= 2 * 50
    assert clock.wall_s > 0 and clock.cpu_s > 0 and clock.contention >= 1.0 and clock.contention_p99 >= 1.0
    assert reference_work() == reference_work()  # the same job every time
