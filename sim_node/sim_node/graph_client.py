"""The bench seen from a participant of the CLI's own: Trigger calls (the ``ros2 service call``
equivalent), the recorder's state, and whether a bench already runs on this domain."""
from __future__ import annotations

import fcntl
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import String
from std_srvs.srv import Trigger


class Client:
    """A small rclpy node for the CLI: Trigger calls, topic watching."""

    def __init__(self, name="amb_bench_cli", namespace="amb"):
        if not rclpy.ok():
            rclpy.init(args=None)
        self.node = Node(name, namespace=namespace)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)

    def trigger(self, service: str, timeout: float = 120.0, wait_service: float = 60.0):
        """(success, message) of a std_srvs/Trigger call; raises TimeoutError."""
        cli = self.node.create_client(Trigger, service)
        try:
            self._until(cli.service_is_ready, wait_service, f"service {self._full(service)} not available")
            future = cli.call_async(Trigger.Request())
            self._until(future.done, timeout, f"service {self._full(service)} did not answer")
            res = future.result()
            return bool(res.success), res.message
        finally:
            self.node.destroy_client(cli)

    def wait_for_service(self, service: str, timeout: float):
        """Spin until ``service`` (std_srvs/Trigger) has a server; TimeoutError after ``timeout`` s."""
        cli = self.node.create_client(Trigger, service)
        try:
            self._until(cli.service_is_ready, timeout, f"service {self._full(service)} not available")
        finally:
            self.node.destroy_client(cli)

    def _until(self, condition, timeout: float, what: str):
        """Spin until ``condition()``; TimeoutError '<what> within <timeout> s' after ``timeout`` s."""
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                raise TimeoutError(f"{what} within {timeout:g} s")
            self.executor.spin_once(timeout_sec=0.1)

    def spin_for(self, seconds: float):
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=min(0.1, max(deadline - time.monotonic(), 0.0)))

    def _full(self, service):
        ns = self.node.get_namespace().rstrip("/")
        return service if service.startswith("/") else f"{ns}/{service}"

    def close(self):
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()


# ---- the recorder's pre-trigger window ----------------------------------------------------------
RECORDER_STATE_TOPIC = "/daq/recording"
#: wall seconds (from the command's start) a fail call gives discovery to show a recorder before it
#: cuts without one: 2 s was too short for a daq_node on a loaded 2-core machine
RECORDER_DISCOVERY_S = 6.0


class RecorderWatch:
    """daq_node's recorder state (``/daq/recording``, JSON, transient local) on a :class:`Client`.

    ``armed`` in that state: a trigger now gets the whole pre-trigger window (the ring holds
    truth and loop rows without a gap over ``pre_trigger_s``; daq_node/README.md).
    """

    def __init__(self, client):
        self.client = client
        self.last = None
        client.node.create_subscription(String, RECORDER_STATE_TOPIC, self._on_state, QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL))

    def _on_state(self, msg):
        try:
            self.last = json.loads(msg.data)
        except ValueError:
            pass

    def present(self) -> bool:
        return self.client.node.count_publishers(RECORDER_STATE_TOPIC) > 0

    def ready(self) -> bool:
        st = self.last or {}
        return bool(st.get("armed") or st.get("recording"))

    def describe(self) -> str:
        st = self.last or {}
        a, b = st.get("buffer_from_s"), st.get("buffer_to_s")
        held = f"{b - a:.4f} s" if a is not None and b is not None else "nothing"
        return f"the recorder's ring holds {held} of its {st.get('pre_trigger_s', float('nan')):g} s pre-trigger window"

    def wait_armed(self, timeout: float, check=None, log=None) -> dict:
        """Spin until the recorder is armed (or recording); TimeoutError after ``timeout`` wall s."""
        deadline = time.monotonic() + timeout
        last_print = time.monotonic()
        while not self.ready():
            if check is not None:
                check()
            if time.monotonic() > deadline:
                raise TimeoutError(f"daq_node did not hold its pre-trigger window within {timeout:g} s: "
                                   f"{self.describe() if self.last else 'no recorder state on /daq/recording'}")
            if log is not None and time.monotonic() - last_print > 10.0:
                last_print = time.monotonic()
                log(f"waiting: {self.describe()}")
            self.client.spin_for(0.1)
        return self.last


def wait_for_recorder(client, timeout: float, log=None, watch=None, since=None) -> str:
    """Before a cut: if a recorder (daq_node) is on the graph, wait until it is armed. Returns
    what was done, for the log. Discovery is given RECORDER_DISCOVERY_S from ``since``."""
    watch = watch or RecorderWatch(client)
    deadline = (time.monotonic() if since is None else since) + RECORDER_DISCOVERY_S
    while not (watch.present() and watch.last is not None):
        if time.monotonic() > deadline:
            return (f"no recorder on /daq/recording within {RECORDER_DISCOVERY_S:g} s of discovery: "
                    f"cut without waiting")
        client.spin_for(0.1)
    if not watch.ready() and log is not None:
        log(f"waiting for the recorder: {watch.describe()}")
    st = watch.wait_armed(timeout, log=log)
    return "recorder recording" if st.get("recording") else "recorder armed (pre-trigger window held)"


#: wall seconds a fail call waits, after the cut, for the recorder to say whether it took the cut
#: (the power_cut event reached daq_node ~1.5 s late under lockstep load; its state is published at
#: once on a new bag and at least every second)
RECORDER_VERDICT_S = 30.0


def recorder_verdict(watch, before: dict | None, timeout: float = RECORDER_VERDICT_S) -> tuple[bool, str]:
    """After a cut: (True, what) once the recorder (``watch``) shows it took the cut - a new
    recording, or the cut noted (``t_cut``) - or (False, why not): the cut ignored (``ignored_cuts``
    grew: its reason), or no word within ``timeout`` wall s. ``before``: its state before the cut."""
    before = before or {}
    ignored0 = int(before.get("ignored_cuts") or 0)
    bag0 = before.get("bag")
    deadline = time.monotonic() + timeout
    while True:
        st = watch.last or {}
        if int(st.get("ignored_cuts") or 0) > ignored0:
            return False, f"daq_node did not record this cut: {st.get('last_ignored_cut') or 'ignored'}"
        if st.get("recording") and st.get("bag") and (st.get("bag") != bag0 or not before.get("recording")):
            return True, f"recorder: recording {st['bag']}"
        if st.get("t_cut") is not None and before.get("t_cut") is None:
            if st.get("recording"):
                return True, f"recorder: recording {st.get('bag')}"
            return False, ("daq_node noted the cut but records no bag of it (auto_trigger is false: "
                           "start one with /daq/start_recording)")
        if time.monotonic() > deadline:
            return False, f"daq_node said nothing of this cut within {timeout:g} s: no bag of it may exist"
        watch.client.spin_for(0.1)


# ---- one bench per domain -------------------------------------------------------------------------
#: the hardware-in-the-loop topics (relative to the namespace): one plant and one controller each
LOOP_TOPICS = ("sensor_voltage", "control_current")
#: wall seconds a new participant listens for an existing bench before amb-bench starts one.
#: Discovery of a running bench on this machine (shared memory, loopback) took 0.2-0.6 s here;
#: the margin is for a loaded machine. A bench found earlier ends the wait at once.
GRAPH_WAIT_S = 3.0


def bench_on_graph(nodes, namespace="/amb", wait=GRAPH_WAIT_S) -> list[str]:
    """What of a bench is already on this process's ROS domain: [] if nothing, else descriptions.

    Looks (for up to ``wait`` wall seconds, from a participant of its own) for nodes called
    ``nodes`` in ``namespace`` and for publishers on the loop topics. A second plant or
    controller on the same domain joins the first bench's loop (both controllers see both sample
    streams), so ``amb-bench up`` refuses to start then.
    """
    ns = "/" + namespace.strip("/")
    ctx = Context()
    # no rclpy signal handlers: Ctrl-C stays amb-bench's
    rclpy.init(args=None, context=ctx, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    found: list[str] = []
    try:
        node = Node("amb_bench_graph_check", context=ctx, start_parameter_services=False, enable_rosout=False)
        deadline = time.monotonic() + wait
        present: set[str] = set()
        pubs = dict.fromkeys(LOOP_TOPICS, 0)
        while True:
            present |= {f"{ns}/{n}" for n, where in node.get_node_names_and_namespaces()
                        if where == ns and n in nodes}
            for t in LOOP_TOPICS:
                pubs[t] = max(pubs[t], node.count_publishers(f"{ns}/{t}"))
            found = ([f"nodes {', '.join(sorted(present))}"] if present else []) + \
                [f"{n} publisher{'s' if n > 1 else ''} on {ns}/{t}" for t, n in pubs.items() if n]
            if found:
                # the rest of that bench arrives within moments: name all of it
                deadline = min(deadline, time.monotonic() + 1.0)
            if time.monotonic() >= deadline:
                return found
            time.sleep(0.05)
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.shutdown(context=ctx)


#: an amb-bench process that starts a bench holds an flock on its domain's file here for its whole
#: life (the kernel drops it when the process ends, however it ends), so a second one is refused
#: even while the first one's nodes are still starting and not yet on the graph
BENCH_LOCK_DIR = Path(tempfile.gettempdir()) / "amb_bench_up"
_held_domain_locks: dict[str, object] = {}


def hold_domain_lock(domain: str, kind: str = "up") -> bool:
    """Take this process's lock of ``domain`` (idempotent); False when another process holds it.
    ``kind``: what is locked ("up": a bench on the domain; "qualify": a qualification over it)."""
    key = f"{kind}:{domain}"
    if key in _held_domain_locks:
        return True
    folder = BENCH_LOCK_DIR if kind == "up" else BENCH_LOCK_DIR.with_name(f"amb_bench_{kind}")
    folder.mkdir(parents=True, exist_ok=True)
    f = open(folder / f"{domain}.lock", "w")
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        f.close()
        return False
    _held_domain_locks[key] = f
    return True


def refuse_if_bench_running(prog: str, nodes) -> None:
    """Exit (code 2, one line naming the domain) when a bench is on this domain already: another
    amb-bench holds the domain's lock (its nodes may still be starting), or bench nodes are on the
    graph (started by other means, or left by a killed amb-bench)."""
    found = bench_on_graph(nodes)
    if found:
        domain = os.environ.get("ROS_DOMAIN_ID") or "0 (ROS_DOMAIN_ID unset)"
        print(f"{prog}: refused: a bench is already running on ROS_DOMAIN_ID={domain} ({'; '.join(found)}); "
              f"stop it, or choose another ROS_DOMAIN_ID", file=sys.stderr, flush=True)
        raise SystemExit(2)
    if not hold_domain_lock(os.environ.get("ROS_DOMAIN_ID") or "0"):
        domain = os.environ.get("ROS_DOMAIN_ID") or "0 (ROS_DOMAIN_ID unset)"
        print(f"{prog}: refused: a bench is already running on ROS_DOMAIN_ID={domain} (another amb-bench "
              f"holds {BENCH_LOCK_DIR}; its nodes may still be starting); stop it, or choose another "
              f"ROS_DOMAIN_ID", file=sys.stderr, flush=True)
        raise SystemExit(2)
