import time

import numpy as np
import zmq

from spd_hw import _messages as messages
from spd_hw._node import Node


def _wait(sub, n=1, timeout_s=5.0):
    got = []
    t_end = time.monotonic() + timeout_s
    while len(got) < n and time.monotonic() < t_end:
        got += sub.poll(timeout_ms=20)
    return got


def _connected_pair(tmp_path, mode="latest", topics=("command",)):
    ctx = zmq.Context()
    pub = Node("pub", tmp_path, ctx)
    pub.bind()
    sub_node = Node("sub", tmp_path, ctx)
    sub = sub_node.subscribe("pub", topics, mode=mode)
    # Slow joiner: publish until the subscriber sees something.
    for _ in range(200):
        pub.publish_msg(messages.JointCommand(q_rad=np.zeros(56)))
        if sub.poll(timeout_ms=10):
            break
    return ctx, pub, sub_node, sub


def test_latest_value_subscription_keeps_only_the_newest_message(tmp_path):
    ctx, pub, sub_node, sub = _connected_pair(tmp_path)
    for i in range(50):
        pub.publish_msg(messages.JointCommand(q_rad=np.full(56, float(i))))
    time.sleep(0.2)
    got = sub.poll()
    assert len(got) == 1  # one message per topic comes out of a drain
    cmd, _t = sub.get("command", messages.JointCommand)
    assert cmd.q_rad[0] == 49.0  # the newest, not a backlog
    pub.close(), sub_node.close(), ctx.term()


def test_all_mode_subscription_receives_every_message_in_order(tmp_path):
    ctx, pub, sub_node, sub = _connected_pair(tmp_path, mode="all")
    sub.poll()
    for i in range(100):
        pub.publish_msg(messages.JointCommand(q_rad=np.full(56, float(i))))
    got = _wait(sub, 100)
    assert [int(m["q_rad"][0]) for m in got] == list(range(100))
    assert [m.seq for m in got] == sorted(m.seq for m in got)
    pub.close(), sub_node.close(), ctx.term()


def test_malformed_frames_are_counted_and_the_subscriber_keeps_working(tmp_path):
    ctx, pub, sub_node, sub = _connected_pair(tmp_path, mode="all")
    sub.poll()
    raw = pub._publisher()
    raw.send_multipart([b"command", b"{broken", b""])
    raw.send_multipart([b"command"])
    raw.send_multipart([b"command", b'{"v":1,"topic":"command","seq":0,"t_ns":0,"fields":[]}', b""])
    pub.publish_msg(messages.JointCommand(q_rad=np.ones(56)))
    got = _wait(sub, 2)
    got = [m for m in got]
    assert sub.rejects.counts["bad_json"] == 1 and sub.rejects.counts["frame_count"] == 1
    assert sub.get("command", messages.JointCommand)[0].q_rad[0] == 1.0
    # A well-formed message that does not match the schema is rejected by `get`.
    assert len(got) == 2
    pub.close(), sub_node.close(), ctx.term()


def test_schema_mismatch_is_counted_by_get(tmp_path):
    ctx, pub, sub_node, sub = _connected_pair(tmp_path)
    pub.publish("command", {"q_rad": np.zeros(3)})
    time.sleep(0.1)
    sub.poll()
    assert sub.get("command", messages.JointCommand) is None
    assert sub.rejects.counts["schema"] == 1
    pub.close(), sub_node.close(), ctx.term()


def test_spin_runs_stop_hooks_and_writes_stats(tmp_path):
    node = Node("n", tmp_path)
    stopped = []
    node.on_stop.append(lambda: stopped.append(True))
    stats = node.spin(100.0, lambda: None, max_ticks=10)
    assert stats.ticks == 10 and stopped == [True]
    assert (tmp_path / "n.stats.json").exists()
    node.close()
