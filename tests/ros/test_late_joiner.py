"""What a node that joins a running bench late gets: the plant's state (the session's start, the
latest power cut and restore) on /amb/plant_state, and the static frames the headers name.

/amb/events keeps only its last 100 events (transient local) while a drop emits ~1,000 contact,
slip and stick events: a recorder or a test that joined after a drop missed `start` and
`power_cut` there (issue 13, item 8). The frames (amb_rotor, cb_left, cb_right) had no transforms
at all.
"""
from __future__ import annotations

import importlib.util
import json
import re
import threading
import time

import pytest
import yaml

from _graph import STARTUP_S, Domain, Observer, bench


@pytest.fixture(scope="module")
def paper_bench():
    """(domain, observer) of one default bench (sim_node + controller_node) shared by the tests that
    start the default bench: starting one costs ~5 s here. The frames test only reads the latched
    frames and the 1 kHz topics; the late-joiner test needs a session without an earlier cut, which
    the frames test never makes, so the two tests pass in either order on the one bench."""
    domain = Domain()
    obs = Observer(domain)
    b = None
    try:
        b = bench(domain).start()
        yield domain, obs
    finally:
        if b is not None:
            b.stop()
        obs.close()
        domain.release()


class LateJoiner:
    """A subscriber in a context of its own (as a node started later would be), spinning in a thread."""

    def __init__(self, domain, topic, msg_type, qos):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain.id)
        self.node = Node("late_joiner", context=self.ctx)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.msgs: list = []
        self.node.create_subscription(msg_type, topic, self.msgs.append, qos)
        self._stop = False
        self.th = threading.Thread(target=self._spin, daemon=True)
        self.th.start()

    def _spin(self):
        while not self._stop:
            self.ex.spin_once(timeout_sec=0.05)

    def wait(self, n, timeout=30.0):
        deadline = time.monotonic() + timeout
        while len(self.msgs) < n:
            assert time.monotonic() < deadline, f"late joiner got {len(self.msgs)} of {n} messages"
            time.sleep(0.05)
        return list(self.msgs)

    def close(self):
        import rclpy
        self._stop = True
        self.th.join(2.0)
        self.ex.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.shutdown(context=self.ctx)


def _state_joiner(domain):
    from std_msgs.msg import String
    from amb_ros import lockstep as LS
    return LateJoiner(domain, "/amb/plant_state", String, LS.PLANT_STATE_QOS)


def test_a_late_joiner_after_a_drop_gets_the_start_and_the_power_cut(params, paper_bench):
    domain, observer = paper_bench
    ts = 1.0 / params.controller.sample_rate
    ok, message = observer.trigger("restore")
    assert ok, message
    ok, message = observer.trigger("fail")
    assert ok, message
    t_cut = float(re.search(r"power cut at t=([0-9.]+) s", message).group(1))
    # the regime of the defect: more events since the start than /amb/events keeps (100)
    observer.wait_for(lambda: len(observer.kinds()) > 150, STARTUP_S, "the drop's events to pass 150")
    with observer.lock:
        cut_event = [e for e in observer.events if e["kind"] == "power_cut"][0]

    late = _state_joiner(domain)
    try:
        (msg,) = late.wait(1)
        state = json.loads(msg.data)
        assert state["session"]["kind"] == "start" and state["session"]["t"] == 0.0
        assert "catcher=ddcb" in state["session"]["detail"]
        assert state["kind"] == "power_cut" and state["power"] == "off"
        assert state["last"]["power_cut"] == cut_event, "the very event /amb/events carried"
        assert abs(state["last"]["power_cut"]["t"] - t_cut) <= 1.5 * ts
        assert state["count"] == {"start": 1, "power_cut": 1}

        # live: the restore arrives as the next state, with the cut still in it
        ok, message = observer.trigger("restore")
        assert ok, message
        msgs = late.wait(2)
        after = json.loads(msgs[-1].data)
        assert after["kind"] == "restore" and after["power"] == "on"
        assert after["last"]["power_cut"] == cut_event and after["count"]["restore"] == 1
    finally:
        late.close()

    # a second late joiner, after the restore: one message, the whole state
    late = _state_joiner(domain)
    try:
        (msg,) = late.wait(1)
        state = json.loads(msg.data)
        assert state["kind"] == "restore" and state["session"]["kind"] == "start"
        assert state["last"]["power_cut"] == cut_event
        time.sleep(0.5)
        assert len(late.msgs) == 1, "keep last 1: the latest state only"
    finally:
        late.close()


def _l_b():
    """l_b (m), Table 2, read from paper.yaml as text (not through the loader)."""
    from amb_params import DEFAULT_PARAMETERS_FILE
    return yaml.safe_load(DEFAULT_PARAMETERS_FILE.read_text())["rotor"]["cb_offset_m"]


def _check_frames(transforms):
    by_child = {t.child_frame_id: t for t in transforms}
    assert set(by_child) == {"amb_rotor", "cb_left", "cb_right"}
    lb = _l_b()
    for child, z in (("amb_rotor", 0.0), ("cb_left", -lb), ("cb_right", lb)):
        t = by_child[child]
        assert t.header.frame_id == "amb_housing"
        tr, q = t.transform.translation, t.transform.rotation
        assert (tr.x, tr.y, tr.z) == (0.0, 0.0, z), (child, tr)
        assert (q.x, q.y, q.z, q.w) == (0.0, 0.0, 0.0, 1.0), (child, q)


def test_the_frames_the_headers_name_are_latched_with_the_catcher_planes_at_minus_plus_l_b(paper_bench):
    from geometry_msgs.msg import TransformStamped
    from amb_ros import lockstep as LS
    domain, observer = paper_bench
    observer.wait_for(lambda: len(observer.joints) > 0 and len(observer.contacts["left"]) > 0, STARTUP_S,
                      "joint states and contact wrenches")
    late = LateJoiner(domain, "/amb/frames", TransformStamped, LS.static_frames_qos(3))
    try:
        transforms = late.wait(3)
        _check_frames(transforms)
        # every frame a header names has a transform
        named = {observer.joints[0].header.frame_id, observer.contacts["left"][0].header.frame_id,
                 observer.contacts["right"][0].header.frame_id}
        assert named == {"amb_rotor", "cb_left", "cb_right"}
        assert named <= {t.child_frame_id for t in transforms}
    finally:
        late.close()


@pytest.mark.skipif(importlib.util.find_spec("tf2_msgs") is None,
                    reason="tf2_msgs is not among the PyPI wheels (no ros-jazzy-tf2-msgs): /tf_static is "
                           "published only where a ROS install provides it; /amb/frames carries the same transforms")
def test_tf_static_carries_the_same_frames(domain, start_bench):
    from tf2_msgs.msg import TFMessage
    from amb_ros import lockstep as LS
    start_bench(nodes=("sim_node",))
    late = LateJoiner(domain, "/tf_static", TFMessage, LS.static_frames_qos(1))
    try:
        (msg,) = late.wait(1, timeout=STARTUP_S)
        _check_frames(msg.transforms)
    finally:
        late.close()
