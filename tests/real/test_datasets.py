"""The dataset registry: mirror first, then the cache, then a pooch download checked by
sha256; one clear line when nothing works."""

from __future__ import annotations

import bz2
import hashlib
import http.server
import re
import threading
from functools import partial

import pytest

from benchmarks import datasets
from benchmarks.datasets import DATASETS, DataFile, Dataset, DataUnavailable, locate

LOG_TEXT = b"# tiny\nODOM 0 0 0 0 0 0 1.0 h 0.0\n"


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


@pytest.fixture
def server(tmp_path):
    """A local HTTP server on 127.0.0.1 serving tmp_path/www; shut down after the test."""
    root = tmp_path / "www"
    root.mkdir()
    handler = partial(http.server.SimpleHTTPRequestHandler, directory=str(root))
    handler.log_message = lambda *a, **k: None
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    httpd.timeout = 5
    thread = threading.Thread(target=httpd.serve_forever, kwargs={"poll_interval": 0.05},
                              daemon=True)
    thread.start()
    yield root, f"http://127.0.0.1:{httpd.server_address[1]}/"
    httpd.shutdown()
    httpd.server_close()
    thread.join(timeout=5)


def _tiny(url: str, sha: str | None, download_sha: str | None = None) -> Dataset:
    return Dataset("tiny", "a tiny log", "nobody", DataFile("tiny.clf", sha, url, download_sha),
                   None)


def test_downloads_a_bz2_into_the_cache_checks_it_and_reuses_it(server, tmp_path):
    root, base = server
    packed = bz2.compress(LOG_TEXT)
    (root / "tiny.clf.bz2").write_bytes(packed)
    data = _tiny(base + "tiny.clf.bz2", _sha(LOG_TEXT), _sha(packed))
    cache = tmp_path / "cache"
    path = locate(data, data.log, mirrors=[], cache=cache)
    assert path == cache / "tiny" / "tiny.clf"
    assert path.read_bytes() == LOG_TEXT
    (root / "tiny.clf.bz2").unlink()  # the server no longer has it: the cache serves
    assert locate(data, data.log, mirrors=[], cache=cache) == path


def test_a_download_with_the_wrong_hash_is_refused_and_not_kept(server, tmp_path):
    root, base = server
    (root / "tiny.clf").write_bytes(LOG_TEXT)
    data = _tiny(base + "tiny.clf", "0" * 64)
    with pytest.raises(DataUnavailable, match="does not have the registered sha256") as err:
        locate(data, data.log, mirrors=[], cache=tmp_path / "cache")
    assert "\n" not in str(err.value)
    assert not (tmp_path / "cache" / "tiny" / "tiny.clf").exists()


def test_the_mirror_comes_first_and_is_checked(tmp_path, monkeypatch):
    mirror = tmp_path / "mirror"
    (mirror / "tiny").mkdir(parents=True)
    (mirror / "tiny" / "tiny.clf").write_bytes(LOG_TEXT)
    monkeypatch.setenv("CORRIDOR_ENV_DATA", str(mirror))
    assert datasets.mirror_folders()[0] == mirror
    data = _tiny("http://127.0.0.1:9/never-fetched.clf", _sha(LOG_TEXT))
    assert locate(data, data.log, cache=tmp_path / "cache") == mirror / "tiny" / "tiny.clf"
    bad = _tiny("http://127.0.0.1:9/x.clf", "1" * 64)
    with pytest.raises(DataUnavailable, match="expected 1111"):
        locate(bad, bad.log, cache=tmp_path / "cache")


def test_offline_with_no_mirror_is_one_line_saying_what_to_download_and_where(tmp_path):
    # port 9 (discard) on 127.0.0.1: nothing listens, the connection is refused at once
    data = _tiny("http://127.0.0.1:9/tiny.clf.bz2", _sha(LOG_TEXT), _sha(b"x"))
    target = tmp_path / "mirror"
    with pytest.raises(DataUnavailable) as err:
        locate(data, data.log, mirrors=[target], cache=tmp_path / "cache")
    msg = str(err.value)
    assert "\n" not in msg
    assert "download http://127.0.0.1:9/tiny.clf.bz2 and bunzip2 it" in msg
    assert f"put it at {target / 'tiny' / 'tiny.clf'}" in msg


def test_a_file_with_no_known_hash_is_never_downloaded(tmp_path):
    data = _tiny("http://127.0.0.1:9/tiny.clf", None)
    with pytest.raises(DataUnavailable, match="no known sha256.*put it at"):
        locate(data, data.log, mirrors=[], cache=tmp_path / "cache")


def test_the_registry_names_the_five_logs_with_hashes_and_citations():
    assert set(DATASETS) == {"intel", "aces", "fr079", "mit-csail", "mit-killian"}
    for d in DATASETS.values():
        assert "Kuemmerle" in d.citation and d.recorded_by in d.citation
        for f in (d.log, d.relations):
            assert f is None or f.sha256 is None or re.fullmatch("[0-9a-f]{64}", f.sha256)
            if f is not None and f.compressed:
                assert re.fullmatch("[0-9a-f]{64}", f.download_sha256)
    assert DATASETS["intel"].log.sha256.startswith("8db0ad62")
    with pytest.raises(ValueError, match="registered: intel, aces"):
        datasets.dataset("nope")


def _real_args(*argv: str):
    import argparse

    from benchmarks import real_data

    parser = argparse.ArgumentParser()
    real_data.add_arguments(parser)
    return real_data, parser.parse_args(list(argv))


def test_benchmark_real_takes_a_dataset_from_the_mirror(tmp_path, monkeypatch, excerpt_log,
                                                        excerpt_relations, capsys):
    # a mirror holding the excerpt under the registry's names, with the hashes registered
    mirror = tmp_path / "mirror" / "intel"
    mirror.mkdir(parents=True)
    for src, name in ((excerpt_log, "intel.clf"), (excerpt_relations, "intel.relations")):
        (mirror / name).write_bytes(src.read_bytes())
    reg = DATASETS["intel"]
    fake = Dataset("intel", reg.title, reg.recorded_by,
                   DataFile("intel.clf", _sha(excerpt_log.read_bytes()), reg.log.url),
                   DataFile("intel.relations", _sha(excerpt_relations.read_bytes()),
                            reg.relations.url))
    monkeypatch.setitem(DATASETS, "intel", fake)
    monkeypatch.setenv("CORRIDOR_ENV_DATA", str(tmp_path / "mirror"))
    real_data, args = _real_args("--dataset", "intel", "--localizers", "odometry",
                                 "--out", str(tmp_path / "out"), "--jobs", "1")
    assert real_data.run(args) == 0
    out = capsys.readouterr().out
    assert "intel.clf: 101 scans, 16 relations" in out and "0.220 +/- 0.296" in out


def test_benchmark_real_offline_with_no_mirror_says_what_to_download(tmp_path, monkeypatch):
    reg = DATASETS["aces"]
    offline = Dataset("aces", reg.title, reg.recorded_by,
                      DataFile("aces.clf", reg.log.sha256, "http://127.0.0.1:9/aces.clf.bz2",
                               reg.log.download_sha256),
                      DataFile("aces.relations", reg.relations.sha256,
                               "http://127.0.0.1:9/aces.relations"))
    monkeypatch.setitem(DATASETS, "aces", offline)
    monkeypatch.setattr(datasets, "mirror_folders", lambda: [])
    monkeypatch.setenv("CORRIDOR_ENV_CACHE", str(tmp_path / "cache"))
    real_data, args = _real_args("--dataset", "aces", "--out", str(tmp_path / "out"))
    with pytest.raises(DataUnavailable) as err:
        real_data.run(args)
    msg = str(err.value)
    assert "\n" not in msg and "download http://127.0.0.1:9/aces.clf.bz2 and bunzip2 it" in msg
    assert str(tmp_path / "cache" / "aces" / "aces.clf") in msg
    assert not (tmp_path / "out").exists()  # nothing ran
