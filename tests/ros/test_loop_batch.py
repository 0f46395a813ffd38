"""/amb/truth/loop: the lockstep loop as the plant saw it, in batches. Every sample once, in order,
and each row equal, bit for bit, to the sensor_voltage sample the plant published for it and to
the control_current reply it held (read here off their own wait sets, as the controller does)."""
from __future__ import annotations

import threading

import numpy as np

from _graph import STARTUP_S, Observer
from conftest import assert_alive

DURATION = 0.02     # s of sim time: 2000 samples at 100 kHz
COLUMNS = ("t", "k", "v_x1", "v_y1", "v_x2", "v_y2", "i_x1", "i_y1", "i_x2", "i_y2",
           "zeta_x1", "zeta_y1", "zeta_x2", "zeta_y2")


class _LoopReader:
    """Every sensor_voltage and control_current message (own wait sets) and every truth/loop batch."""

    def __init__(self, obs):
        from std_msgs.msg import Float64MultiArray
        from amb_ros import lockstep as LS
        self.obs = obs
        self.batches, self.labels, self.sensor, self.command = [], [], [], []
        obs.node.create_subscription(Float64MultiArray, "truth/loop", self._on_batch, LS.TRUTH_QOS)
        deep = LS.LOOP_QOS.__class__(depth=100000, reliability=LS.LOOP_QOS.reliability, history=LS.LOOP_QOS.history)
        self.inboxes = [(LS.Inbox(obs.node, Float64MultiArray, LS.SENSOR_TOPIC, deep), self.sensor),
                        (LS.Inbox(obs.node, Float64MultiArray, LS.COMMAND_TOPIC, deep), self.command)]
        self._stop = False
        self.threads = [threading.Thread(target=self._drain, args=ib, daemon=True) for ib in self.inboxes]
        for t in self.threads:
            t.start()

    def _on_batch(self, msg):
        d = msg.layout.dim
        with self.obs.lock:
            self.labels.append((d[0].label, d[1].label, int(d[1].size)))
            self.batches.append(np.array(msg.data).reshape(int(d[0].size), int(d[1].size)))

    def _drain(self, inbox, out):
        while not self._stop:
            msg = inbox.take(0.1)
            if msg is not None:
                with self.obs.lock:
                    out.append(tuple(msg.data))

    def close(self):
        self._stop = True
        for t in self.threads:
            t.join(2.0)
        for ib, _ in self.inboxes:
            ib.close()


def _by_k(samples):
    seq = {}
    for s in samples:
        seq.setdefault(int(s[0]), s)        # the handshake repeats sample 0: identical copies
    return seq


def test_the_loop_batches_hold_every_sample_as_published_and_held(params, domain, start_bench):
    rate = params.controller.sample_rate
    n = int(round(DURATION * rate))
    obs = Observer(domain)
    reader = _LoopReader(obs)
    try:
        # the controller first, so its control_current publisher has matched this reader before the
        # plant (waiting for both sensor_voltage readers: the controller and this test) sends sample 0
        ctrl = start_bench(nodes=("controller_node",))
        obs.wait_for(lambda: reader.inboxes[1][0].publisher_count() >= 1, STARTUP_S, "control_current matched")
        b = start_bench({"sim_node.duration_s": DURATION, "sim_node.startup_subscribers": 2}, nodes=("sim_node",))
        obs.wait_for(lambda: b.procs["sim_node"].poll() is not None, STARTUP_S, "sim_node to finish")
        assert b.procs["sim_node"].poll() == 0, b.procs["sim_node"].last_error()
        assert_alive(ctrl)
        obs.wait_for(lambda: sum(r.shape[0] for r in reader.batches) >= n and len(_by_k(reader.command)) >= n,
                     30, f"{n} loop rows and replies")
        with obs.lock:
            batches, labels = list(reader.batches), list(reader.labels)
            sensor, command = _by_k(reader.sensor), _by_k(reader.command)
    finally:
        reader.close()
        obs.close()
    assert set(labels) == {("samples", ",".join(COLUMNS), len(COLUMNS))}
    rows = np.concatenate(batches)
    k = rows[:, 1].astype(np.int64)
    assert np.array_equal(k, np.arange(n)), "every sample once, in order"
    assert np.array_equal(rows[:, 0], np.arange(n) * (1.0 / rate)), "t = k Ts"
    assert sorted(sensor) == sorted(command) == list(range(n))
    published = np.array([sensor[i] for i in range(n)])
    held = np.array([command[i] for i in range(n)])
    np.testing.assert_array_equal(rows[:, 0:2], published[:, [1, 0]])      # same t and k
    np.testing.assert_array_equal(rows[:, 2:6], published[:, 2:6])          # the volts sent
    np.testing.assert_array_equal(rows[:, 6:14], held[:, 2:10])             # the command held (no delay)
    assert np.all(rows[:, 10:14] == 1.0) and np.ptp(rows[:, 6:10]) > 0.0     # powered, and the PID acts
