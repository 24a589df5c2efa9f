"""The Foxglove live view: a WebSocket client subscribes and receives the loop's scans and
poses, decoded with the schemas the server advertises; the MCAP it writes is deterministic."""

from __future__ import annotations

import base64
import json
import struct
import threading
import time

import numpy as np
import pytest
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

from corridor_env.live import TOPICS, LiveView
from corridor_env.loop import run_episode
from corridor_env.loop_cli import main as loop_main

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
"""The Foxglove WebSocket protocol (foxglove-sdk 0.30 names it foxglove.sdk.v1)."""
EPISODE = {"scenario": "straight", "localizer": "split_merge", "planner": "wavefront",
           "seed": 0, "max_steps": 15}


def decoder(channel: dict):
    """The protobuf message class of an advertised channel, from its FileDescriptorSet."""
    assert channel["encoding"] == "protobuf" and channel["schemaEncoding"] == "protobuf"
    files = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(channel["schema"]))
    pool = descriptor_pool.DescriptorPool()
    for f in files.file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(channel["schemaName"]))


def client(url: str, got: dict[str, list], ready: threading.Event) -> None:
    """Subscribe to every advertised channel and collect decoded messages by topic."""
    with connect(url, subprotocols=SUBPROTOCOLS, proxy=None, open_timeout=10) as ws:
        channels: dict[int, dict] = {}
        subscriptions: dict[int, int] = {}
        try:
            while True:
                frame = ws.recv(timeout=30)
                if isinstance(frame, str):
                    message = json.loads(frame)
                    if message["op"] != "advertise":
                        continue
                    new = []
                    for ch in message["channels"]:
                        sub_id = len(subscriptions) + 1
                        channels[ch["id"]] = {**ch, "cls": decoder(ch)}
                        subscriptions[sub_id] = ch["id"]
                        new.append({"id": sub_id, "channelId": ch["id"]})
                    ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
                    if {c["topic"] for c in channels.values()} >= set(TOPICS):
                        ready.set()
                    continue
                if frame[0] != 1:  # 1: message data; 2: the server's time
                    continue
                _, sub_id, log_time = struct.unpack_from("<BIQ", frame)
                ch = channels[subscriptions[sub_id]]
                got.setdefault(ch["topic"], []).append((log_time, ch["cls"].FromString(frame[13:])))
        except ConnectionClosed:
            pass


def test_a_websocket_client_receives_scans_and_poses():
    got: dict[str, list] = {}
    ready = threading.Event()
    with LiveView(port=0, speed=0.0, wait_s=30.0) as live:
        assert live.url.startswith("ws://127.0.0.1:")
        thread = threading.Thread(target=client, args=(live.url, got, ready), daemon=True)
        thread.start()
        assert ready.wait(30)
        result = run_episode(**EPISODE, observer=live)
        n = len(result.trace.time)
        deadline = time.monotonic() + 30
        while len(got.get("/pose/true", ())) < n and time.monotonic() < deadline:
            time.sleep(0.02)  # the server sends from its own thread: let it catch up
    thread.join(30)
    assert not thread.is_alive()
    tr = result.trace
    n = len(tr.time)
    scans = [m for _, m in got["/scan"]]
    assert len(scans) == n, [t for t, _ in got["/scan"]]
    for k in (0, n // 2, n - 1):
        assert scans[k].frame_id == "laser"
        np.testing.assert_array_equal(np.array(scans[k].ranges), tr.ranges[k])
        assert scans[k].start_angle == pytest.approx(-np.pi / 2)
        assert scans[k].end_angle == pytest.approx(np.pi / 2)
    for topic, poses in (("/pose/estimate", tr.estimate), ("/pose/true", tr.true_pose)):
        msgs = got[topic]
        assert len(msgs) == n
        for (log_time, msg), pose, t in zip(msgs, poses, tr.time, strict=True):
            assert msg.frame_id == "world" and log_time == round(t * 1e9)
            p, q = msg.pose.position, msg.pose.orientation
            assert (p.x, p.y) == pytest.approx(tuple(pose[:2]))
            assert 2 * np.arctan2(q.z, q.w) == pytest.approx(pose[2])
    frames = {t.child_frame_id for _, m in got["/tf"] for t in m.transforms}
    assert frames == {"base_link", "base_link_true", "laser"}
    walls = got["/map"][0][1].entities[0]
    assert walls.id == "walls" and len(walls.lines[0].points) > 0
    assert got["/planner/path"] and got["/planner/target"]


def test_the_mcap_is_the_same_for_the_same_seed(tmp_path):
    files = []
    for name in ("a.mcap", "b.mcap"):
        with LiveView(port=None, mcap=tmp_path / name, speed=0.0) as live:
            run_episode(**EPISODE, observer=live)
        files.append((tmp_path / name).read_bytes())
    assert files[0] == files[1]
    assert files[0].startswith(b"\x89MCAP0\r\n")
    for topic in TOPICS:
        assert topic.encode() in files[0]
    with pytest.raises(ValueError, match="exists"):
        LiveView(port=None, mcap=tmp_path / "a.mcap")


def test_live_view_rejects_bad_settings():
    for kwargs in ({"port": None}, {"port": 70000}, {"port": 0, "speed": -1.0},
                   {"port": 0, "wait_s": float("nan")}):
        with pytest.raises(ValueError, match="LiveView"):
            LiveView(**kwargs)


def test_loop_cli_writes_an_mcap(tmp_path, capsys):
    out = tmp_path / "run.mcap"
    argv = ["--max-steps", "5", "--foxglove", "--foxglove-port", "0", "--foxglove-speed", "0",
            "--mcap", str(out)]
    assert loop_main(argv) in (0, 1)
    assert out.read_bytes().startswith(b"\x89MCAP0\r\n")
    assert "ws://127.0.0.1:" in capsys.readouterr().err
    assert loop_main(argv) == 2  # the MCAP exists: refused before the run
    assert "--overwrite" in capsys.readouterr().err
