"""Network: two network namespaces joined by a veth pair, both made by the test (addresses from
TEST-NET-1, 192.0.2.0/24, which exist only inside these namespaces and are never routed).

* distributed on purpose (README: ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET and the same ROS_DOMAIN_ID on
  both): controller_node in one namespace, sim_node and daq_node in the other; the loop levitates
  across the veth, /amb/fail from the controller's side drops the rotor, the DAQ records it;
* the default (localhost-only discovery): a "laptop" in the other namespace on the same domain -
  listening on the subnet, on localhost, or naming the bench's address in ROS_STATIC_PEERS - does
  not see the bench and cannot trip it; neither does a node on the bench's own machine with another
  ROS_DOMAIN_ID.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from _faults import STARTUP_S, Bench, Domain, deserialize, read_bag_raw, run_cli

A_ADDR, B_ADDR = "192.0.2.1", "192.0.2.2"


def _ip(*args):
    return subprocess.run(["ip", *args], capture_output=True, text=True)


@pytest.fixture()
def netns_pair():
    """(controller-side namespace, rig-side namespace, veth of each); removed at teardown."""
    tag = str(os.getpid() % 100000)
    a, b, va, vb = f"amb_ctl_{tag}", f"amb_rig_{tag}", f"vctl{tag}", f"vrig{tag}"
    steps = [("netns", "add", a), ("netns", "add", b),
             ("link", "add", va, "type", "veth", "peer", "name", vb),
             ("link", "set", va, "netns", a), ("link", "set", vb, "netns", b),
             ("-n", a, "addr", "add", f"{A_ADDR}/24", "dev", va), ("-n", b, "addr", "add", f"{B_ADDR}/24", "dev", vb),
             ("-n", a, "link", "set", "lo", "up"), ("-n", b, "link", "set", "lo", "up"),
             ("-n", a, "link", "set", va, "up"), ("-n", b, "link", "set", vb, "up"),
             # discovery multicast (SPDP) leaves through the veth
             ("-n", a, "route", "add", "224.0.0.0/4", "dev", va), ("-n", b, "route", "add", "224.0.0.0/4", "dev", vb)]
    try:
        for i, step in enumerate(steps):
            r = _ip(*step)
            if r.returncode != 0:
                if i == 0:
                    pytest.skip(f"network namespaces are not permitted here: ip {' '.join(step)}: "
                                f"{r.stderr.strip()}")
                raise RuntimeError(f"ip {' '.join(step)} failed: {r.stderr.strip()}")
        yield a, b, va, vb
    finally:
        _ip("netns", "del", a)
        _ip("netns", "del", b)          # deleting a namespace deletes its end of the veth pair
        _ip("link", "del", va)


class NetnsBench(Bench):
    """Bench whose nodes run inside a network namespace (``ip netns exec`` execs: same pid)."""

    def __init__(self, netns, **kw):
        self.netns = netns
        super().__init__(**kw)

    def command(self, name):
        return ["ip", "netns", "exec", self.netns] + super().command(name)


def _in(ns):
    return ("ip", "netns", "exec", ns)


def _subnet(domain):
    # UDPv4 only: every sample crosses the veth (no shared-memory shortcut between the namespaces)
    return {**domain.env(), "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "FASTDDS_BUILTIN_TRANSPORTS": "UDPv4"}


def _tx_bytes(ns, dev):
    out = _ip("-n", ns, "-j", "-s", "link", "show", dev).stdout
    return json.loads(out)[0]["stats64"]["tx"]["bytes"]


def _wait_bag(root: Path, timeout):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        done = [p for p in root.iterdir() if (p / "metadata.yaml").exists()]
        if done:
            return done[0]
        time.sleep(0.2)
    raise AssertionError(f"no finished bag under {root} within {timeout:g} s")


def test_controller_in_one_namespace_plant_and_daq_in_the_other(netns_pair, domain, tmp_path):
    a, b, va, vb = netns_pair
    env = _subnet(domain)
    rig = NetnsBench(b, sets={"daq_node.bag_dir": str(tmp_path), "daq_node.pre_trigger_s": 0.005,
                              "daq_node.post_trigger_s": 0.02},
                     nodes=("sim_node", "daq_node"), env=env, out=False)
    ctl = NetnsBench(a, nodes=("controller_node",), env=env, out=False)
    try:
        rig.start()
        ctl.start()
        tx0 = _tx_bytes(a, va)
        rc, out = run_cli(domain, "restore", env=env, prefix=_in(b))     # asked on the rig's side
        assert rc == 0 and "levitated" in out, out
        rc, out = run_cli(domain, "fail", env=env, prefix=_in(a))        # asked on the controller's side
        assert rc == 0 and "message: power cut at t=" in out, out
        bag = _wait_bag(tmp_path, STARTUP_S)
        msgs, meta = read_bag_raw(bag)
        kinds = [json.loads(deserialize(r, "std_msgs/msg/String").data)["kind"] for _, r in msgs["/amb/events"]]
        assert "power_cut" in kinds and "contact" in kinds, kinds
        assert len(msgs["/amb/control_current"]) > 100, "commands from the other namespace were recorded"
        sent = _tx_bytes(a, va) - tx0
        assert sent > 1_000_000, f"the controller's side sent only {sent} B over the veth"
        assert rig.check() is None and ctl.check() is None
        # the controller's namespace has no route to anything but its peer
        assert "192.0.2.0/24" in _ip("-n", a, "route").stdout and "default" not in _ip("-n", a, "route").stdout
    finally:
        ctl.stop()
        rig.stop()


def _laptops_try_to_fail(domain, b, laptops):
    """Start the bench (defaults) in namespace ``b``; every laptop calls fail at once; returns
    {what: (exit code, output)} and the bench's answer to restore afterwards."""
    rig = NetnsBench(b, nodes=("sim_node", "controller_node"), env=domain.env(), out=False)   # the defaults
    try:
        rig.start()
        rc, out = run_cli(domain, "restore", prefix=_in(b))
        assert rc == 0 and "levitated" in out, f"positive control: the bench answers on its machine: {out}"
        procs = {}
        for what, (env, ns) in laptops.items():
            e = {**os.environ, **env, "PYTHONUNBUFFERED": "1"}
            procs[what] = subprocess.Popen([*_in(ns), sys.executable, "-m", "sim_node.bringup", "fail", "--wait", "8"],
                                           env=e, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        results = {what: (p.communicate(timeout=120)[0], p.returncode)[::-1] for what, p in procs.items()}
        after = run_cli(domain, "restore", prefix=_in(b))
        assert rig.check() is None
        return results, after
    finally:
        rig.stop()


def test_a_localhost_bench_is_invisible_from_another_machine_and_another_domain(netns_pair, domain):
    a, b, _va, _vb = netns_pair
    other = Domain()
    try:
        laptops = {
            "laptop, subnet discovery, same domain": ({**domain.env(), "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}, a),
            "laptop, localhost discovery, same domain": (domain.env(), a),
            "bench machine, other domain": (other.env(), b),
        }
        results, (rc, out) = _laptops_try_to_fail(domain, b, laptops)
    finally:
        other.release()
    for what, (code, text) in results.items():
        assert code == 2 and "service /amb/fail not available" in text, f"{what}: {text}"
    assert rc == 0 and "already levitated (power on" in out, f"nobody tripped the bench: {out}"


@pytest.mark.xfail(strict=True, reason="ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (the bench's only guard, "
                   "sim_node/bringup.py Bench and the Makefile) limits the bench's own discovery attempts, not "
                   "who may connect: a node on another machine with ROS_STATIC_PEERS=<bench address> and the same "
                   "ROS_DOMAIN_ID discovers the bench and /amb/fail cuts its power")
def test_a_laptop_naming_the_bench_in_static_peers_cannot_trip_it(netns_pair, domain):
    a, b, _va, _vb = netns_pair
    laptops = {"laptop, ROS_STATIC_PEERS = bench address": (
        {**domain.env(), "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "ROS_STATIC_PEERS": B_ADDR}, a)}
    results, (rc, out) = _laptops_try_to_fail(domain, b, laptops)
    for what, (code, text) in results.items():
        assert code == 2 and "service /amb/fail not available" in text, f"{what}: {text}"
    assert rc == 0 and "already levitated (power on" in out, f"nobody tripped the bench: {out}"
