"""Records, resumable sweeps, backends and --check, on the simulator-free synthetic task."""

import json
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from benchmarks import records as rec
from benchmarks.options import CommonOptions
from benchmarks.parallel import TaskError, run_tasks
from benchmarks.records import RecordStore, config_key, write_json_atomic
from benchmarks.sweep import check_records, run_check, run_sweep, task_name
from benchmarks.synthetic import dead_reckoning_task

TASK = "benchmarks.synthetic:dead_reckoning_task"


def configs(n, steps=300):
    return [dict(seed=s, steps=steps, step_m=0.02, turn_rad=0.002, scale_error=0.01,
                 noise_m=0.001, noise_rad=0.001) for s in range(n)]


def results(records):
    return [(r["key"], r["result"]) for r in records]


def test_key_is_canonical_and_config_sensitive():
    a = {"seed": 1, "params": {"x": 0.1, "y": [1, 2]}}
    b = {"params": {"y": (1, 2), "x": 0.1}, "seed": 1}
    assert config_key(TASK, a) == config_key(TASK, b)
    assert config_key(TASK, a) != config_key(TASK, {**a, "seed": 2})
    assert config_key(TASK, a) != config_key("other:task", a)
    assert config_key(TASK, a) != config_key(TASK, a, version="9.9")


def test_record_round_trip_stores_provenance(tmp_path):
    config = {**configs(1)[0], "scenario_hash": "abc"}
    record = rec.make_record(TASK, config, {"x": 0.1 + 0.2}, {"t": 1e-6})
    store = RecordStore(tmp_path)
    store.write(record)
    loaded = store.load(record["key"])
    assert loaded["result"]["x"] == 0.1 + 0.2  # floats round-trip exactly
    assert loaded["seed"] == 0 and loaded["scenario_hash"] == "abc"
    assert loaded["version"] == rec.corridor_env.__version__
    assert store.keys() == [record["key"]]


def test_atomic_write_leaves_old_file_on_failure(tmp_path, monkeypatch):
    path = tmp_path / "x.json"
    write_json_atomic(path, {"a": 1})

    def broken_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(rec.os, "replace", broken_replace)
    with pytest.raises(OSError):
        write_json_atomic(path, {"a": 2})
    assert json.loads(path.read_text()) == {"a": 1}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.json"]


def test_malformed_record_names_the_file(tmp_path):
    store = RecordStore(tmp_path)
    store.directory.mkdir()
    store.path("deadbeef").write_text("{not json")
    with pytest.raises(ValueError, match="deadbeef.json"):
        store.load("deadbeef")
    store.path("deadbeef").write_text('{"key": 1}')
    with pytest.raises(ValueError, match="lacks field"):
        store.load("deadbeef")


def test_task_must_be_module_level():
    assert task_name(dead_reckoning_task) == TASK
    with pytest.raises(ValueError, match="module-level"):
        task_name(lambda c, r: {})


def test_rerun_skips_finished_records(tmp_path):
    opts = CommonOptions(out=tmp_path, jobs=1)
    first = run_sweep(dead_reckoning_task, configs(4), opts)
    store = RecordStore(tmp_path)
    mtimes = {k: store.path(k).stat().st_mtime_ns for k in store.keys()}
    store.path(first[1]["key"]).unlink()
    again = run_sweep(dead_reckoning_task, configs(4), opts)
    assert results(again) == results(first)
    for k, t in mtimes.items():
        if k != first[1]["key"]:
            assert store.path(k).stat().st_mtime_ns == t  # untouched, not rerun


def test_duplicate_configs_rejected(tmp_path):
    with pytest.raises(ValueError, match="twice"):
        run_sweep(dead_reckoning_task, configs(1) * 2, CommonOptions(out=tmp_path))


def test_failing_task_names_its_config(tmp_path):
    bad = {**configs(1)[0], "steps": 1}
    with pytest.raises(TaskError, match="steps"):
        list(run_tasks(dead_reckoning_task, [bad], tmp_path))
    with pytest.raises(TaskError, match="steps"):
        list(run_tasks(dead_reckoning_task, configs(1) + [bad], tmp_path, jobs=2))


def test_killed_sweep_resumes_to_the_uninterrupted_result(tmp_path):
    n = 8
    killed = tmp_path / "killed"
    script = textwrap.dedent(f"""
        from pathlib import Path
        from benchmarks.options import CommonOptions
        from benchmarks.sweep import run_sweep
        from benchmarks.synthetic import dead_reckoning_task
        import tests_configs
        run_sweep(dead_reckoning_task, tests_configs.configs({n}, steps=20000),
                  CommonOptions(out=Path({str(killed)!r}), jobs=1))
    """)
    (tmp_path / "tests_configs.py").write_text(
        "def configs(n, steps):\n"
        "    return [dict(seed=s, steps=steps, step_m=0.02, turn_rad=0.002, scale_error=0.01,\n"
        "                 noise_m=0.001, noise_rad=0.001) for s in range(n)]\n"
    )
    env = {**os.environ, "PYTHONPATH": str(tmp_path)}
    proc = subprocess.Popen([sys.executable, "-c", script], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    store = RecordStore(killed)
    deadline = time.monotonic() + 60
    while len(store) < 2 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    proc.kill()
    proc.wait()
    assert 2 <= len(store) < n, proc.stderr.read().decode()[-2000:]
    resumed = run_sweep(dead_reckoning_task, configs(n, steps=20000),
                        CommonOptions(out=killed, jobs=2))
    whole = run_sweep(dead_reckoning_task, configs(n, steps=20000),
                      CommonOptions(out=tmp_path / "whole", jobs=1))
    assert results(resumed) == results(whole)
    assert len(store) == n


def test_processes_match_in_process(tmp_path):
    inline = run_sweep(dead_reckoning_task, configs(4), CommonOptions(out=tmp_path / "a", jobs=1))
    pooled = run_sweep(dead_reckoning_task, configs(4), CommonOptions(out=tmp_path / "b", jobs=2))
    assert results(inline) == results(pooled)


def test_ray_matches_local(tmp_path):
    import ray  # the "ray" extra, part of the dev/test install
    local = run_sweep(dead_reckoning_task, configs(3), CommonOptions(out=tmp_path / "a", jobs=1))
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    try:
        remote = run_sweep(dead_reckoning_task, configs(3),
                           CommonOptions(out=tmp_path / "b", jobs=1, backend="ray"))
    finally:
        ray.shutdown()
    assert results(local) == results(remote)


def test_check_confirms_and_detects_tampering(tmp_path, capsys):
    run_sweep(dead_reckoning_task, configs(4), CommonOptions(out=tmp_path))
    assert run_check(CommonOptions(check=tmp_path, check_sample=0)) == 0
    assert "all identical" in capsys.readouterr().out
    store = RecordStore(tmp_path)
    k0, k1 = store.keys()[:2]
    record = store.load(k0)
    record["result"]["ate_rmse_m"] *= 1.0 + 1e-15
    write_json_atomic(store.path(k0), record)
    record = store.load(k1)
    record["config"]["noise_m"] = 0.0
    write_json_atomic(store.path(k1), record)
    outcomes = {o.key: o for o in check_records(tmp_path, 0)}
    assert outcomes[k0].status == "different" and "ate_rmse_m" in outcomes[k0].detail
    assert outcomes[k1].status == "tampered"
    assert [o.status for k, o in outcomes.items() if k not in (k0, k1)] == ["identical"] * 2
    assert run_check(CommonOptions(check=tmp_path, check_sample=0)) == 1


def test_check_sample_is_spread_and_needs_records(tmp_path):
    run_sweep(dead_reckoning_task, configs(5), CommonOptions(out=tmp_path))
    assert len(check_records(tmp_path, 2)) == 2
    with pytest.raises(ValueError, match="no such folder"):
        CommonOptions(check=tmp_path / "nothing")
    (tmp_path / "empty" / "records").mkdir(parents=True)
    with pytest.raises(ValueError, match="no records"):
        check_records(Path(tmp_path / "empty"), 2)
