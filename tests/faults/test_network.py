"""Network: two network namespaces joined by a veth pair, both made by the test (addresses from
TEST-NET-1, 192.0.2.0/24, which exist only inside these namespaces and are never routed).

* distributed on purpose (docs/bench.md: ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET and the same ROS_DOMAIN_ID on
  both): controller_node in one namespace, sim_node and daq_node in the other; the loop levitates
  across the veth, /amb/fail from the controller's side drops the rotor, the DAQ records it;
* the default, closed bench (localhost-only discovery, Fast DDS on loopback and shared memory
  only: sim_node/config/fastdds_localhost.xml via sim_node.network.network_env): a "laptop" in the
  other namespace on the same domain - listening on the subnet, on localhost, or naming the
  bench's address in ROS_STATIC_PEERS - does not see the bench and cannot trip it; neither does a
  node on the bench's own machine with another ROS_DOMAIN_ID. Every socket the bench's nodes listen
  on is bound to 127.0.0.1. Positive control: with localhost-only discovery but Fast DDS's default
  transports (the guard before the profile), the ROS_STATIC_PEERS laptop does trip the bench;
* the rule that decides closed or open (network_env), without namespaces.
"""
from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from _faults import STARTUP_S, Bench, Domain, deserialize, read_bag_raw, run_cli
from sim_node.network import PROFILE_VARS, bench_is_open, localhost_profile_file, network_env

A_ADDR, B_ADDR = "192.0.2.1", "192.0.2.2"


def _ip(*args):
    return subprocess.run(["ip", *args], capture_output=True, text=True)


@contextlib.contextmanager
def _netns_pair(suffix=""):
    """(controller-side namespace, rig-side namespace, veth of each); removed on exit. ``suffix``
    keeps the names of pairs that exist at the same time apart."""
    tag = f"{os.getpid() % 100000}{suffix}"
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


@pytest.fixture()
def netns_pair():
    with _netns_pair() as pair:
        yield pair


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
    # arrival_slack_s 0.02 (default 0.1): the cut is asked by /amb/fail, its event comes with the data
    # (tests/faults/test_soak.py, SLACK), and the test only asks for the bag and what it holds
    rig = NetnsBench(b, sets={"daq_node.bag_dir": str(tmp_path), "daq_node.pre_trigger_s": 0.005,
                              "daq_node.post_trigger_s": 0.02, "daq_node.arrival_slack_s": 0.02},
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
        # the currents the plant held (/amb/truth/loop, columns i_x1..i_y2) came from the controller
        # across the veth: recorded, and the PID acted on them
        loop = [deserialize(r, "std_msgs/msg/Float64MultiArray") for _, r in msgs["/amb/truth/loop"]]
        rows = np.concatenate([np.asarray(m.data).reshape(-1, m.layout.dim[1].size) for m in loop])
        assert rows.shape[0] > 100 and np.ptp(rows[:, 6:10]) > 0.0, "commands from the other namespace were recorded"
        sent = _tx_bytes(a, va) - tx0
        assert sent > 1_000_000, f"the controller's side sent only {sent} B over the veth"
        assert rig.check() is None and ctl.check() is None
        # opened on purpose: Fast DDS's default transports, not the bench's loopback profile
        assert not any(b_.env.get(v) for b_ in (rig, ctl) for v in PROFILE_VARS)
        # the controller's namespace has no route to anything but its peer
        assert "192.0.2.0/24" in _ip("-n", a, "route").stdout and "default" not in _ip("-n", a, "route").stdout
    finally:
        ctl.stop()
        rig.stop()


def _bench_sockets(ns, pids):
    """(address, port) of every UDP socket the processes ``pids`` hold in namespace ``ns``, except
    send sockets: those Fast DDS binds to port 0, so they get ports in ip_local_port_range."""
    lo, hi = map(int, subprocess.run([*_in(ns), "cat", "/proc/sys/net/ipv4/ip_local_port_range"],
                                     capture_output=True, text=True, check=True).stdout.split())
    out = subprocess.run([*_in(ns), "ss", "-H", "-u", "-a", "-n", "-p"], capture_output=True, text=True,
                         check=True).stdout
    found = []
    for line in out.splitlines():
        cols = line.split()
        if not any(f"pid={p}," in line for p in pids):
            continue
        addr, _, port = cols[3].rpartition(":")
        if not lo <= int(port) <= hi:
            found.append((addr, int(port)))
    return found


def _laptops_try_to_fail(domain, b, laptops, env=None):
    """Start the bench (defaults, or ``env`` on top) in namespace ``b``; every laptop calls fail at
    once; returns {what: (exit code, output)}, the bench's answer to restore afterwards and the
    (address, port) of every socket its nodes listen on."""
    rig = NetnsBench(b, nodes=("sim_node", "controller_node"), env={**domain.env(), **(env or {})}, out=False)
    try:
        rig.start()
        rc, out = run_cli(domain, "restore", prefix=_in(b))
        assert rc == 0 and "levitated" in out, f"positive control: the bench answers on its machine: {out}"
        sockets = _bench_sockets(b, [p.proc.pid for p in rig.procs.values()])
        procs = {}
        for what, (env, ns) in laptops.items():
            e = {**os.environ, **env, "PYTHONUNBUFFERED": "1"}
            procs[what] = subprocess.Popen([*_in(ns), sys.executable, "-m", "sim_node.bringup", "fail", "--wait", "8"],
                                           env=e, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        results = {what: (p.communicate(timeout=120)[0], p.returncode)[::-1] for what, p in procs.items()}
        after = run_cli(domain, "restore", prefix=_in(b))
        assert rig.check() is None
        return results, after, sockets
    finally:
        rig.stop()


def _only_loopback(sockets):
    assert sockets, "the bench's nodes listen somewhere (ss inside the namespace)"
    assert {addr for addr, _ in sockets} == {"127.0.0.1"}, f"listening beyond loopback: {sorted(set(sockets))}"


def _static_peer_laptop(domain, a):
    # another machine: Fast DDS defaults (what amb-bench leaves it with SUBNET), names the bench
    return {"laptop, ROS_STATIC_PEERS = bench address": (
        {**domain.env(), "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "ROS_STATIC_PEERS": B_ADDR}, a)}


def _other_laptops(domain, other, a, b):
    return {
        "laptop, subnet discovery, same domain": ({**domain.env(), "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}, a),
        "laptop, localhost discovery, same domain": (domain.env(), a),
        "bench machine, other domain": (other.env(), b),
    }


@pytest.fixture(scope="module")
def closed_bench_attempts():
    """One closed bench (the defaults) in its namespace, and every laptop of the two tests below
    calling fail at once against it: the laptops are separate processes, each judged by its own
    answer, and the bench's answer to restore afterwards says that none of them tripped it. One
    bench start and one 8 s wait serve both tests (they were two identical bench runs).
    Returns (results, restore answer, listening sockets, the laptops of each test)."""
    domain, other = Domain(), Domain()
    try:
        with _netns_pair("s") as (a, b, _va, _vb):
            invisible = _other_laptops(domain, other, a, b)
            static = _static_peer_laptop(domain, a)
            results, after, sockets = _laptops_try_to_fail(domain, b, {**invisible, **static})
    finally:
        other.release()
        domain.release()
    return results, after, sockets, {"invisible": set(invisible), "static": set(static)}


def test_a_localhost_bench_is_invisible_from_another_machine_and_another_domain(closed_bench_attempts):
    results, (rc, out), sockets, laptops = closed_bench_attempts
    assert laptops["invisible"] <= set(results)
    for what in laptops["invisible"]:
        code, text = results[what]
        assert code == 2 and "service /amb/fail not available" in text, f"{what}: {text}"
    assert rc == 0 and "already levitated (power on" in out, f"nobody tripped the bench: {out}"
    _only_loopback(sockets)


def test_a_laptop_naming_the_bench_in_static_peers_cannot_trip_it(closed_bench_attempts):
    results, (rc, out), sockets, laptops = closed_bench_attempts
    assert laptops["static"] <= set(results)
    for what in laptops["static"]:
        code, text = results[what]
        assert code == 2 and "service /amb/fail not available" in text, f"{what}: {text}"
    assert rc == 0 and "already levitated (power on" in out, f"nobody tripped the bench: {out}"
    _only_loopback(sockets)


def test_without_the_loopback_profile_the_static_peers_laptop_does_trip_it(netns_pair, domain, tmp_path):
    """Positive control of the test above: LOCALHOST discovery with Fast DDS's default transports
    (a profiles file of the user's own, which amb-bench keeps) is the guard the bench had before
    config/fastdds_localhost.xml; the same laptop then cuts the power."""
    a, b, _va, _vb = netns_pair
    plain = tmp_path / "plain.xml"
    plain.write_text('<?xml version="1.0" encoding="UTF-8"?>\n'
                     '<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"><profiles>'
                     '<participant profile_name="plain" is_default_profile="true"/></profiles></dds>\n')
    results, (rc, out), sockets = _laptops_try_to_fail(
        domain, b, _static_peer_laptop(domain, a), env={v: str(plain) for v in PROFILE_VARS})
    for what, (code, text) in results.items():
        assert code == 0 and "message: power cut at t=" in text, f"{what}: {text}"
    assert rc == 0 and "levitated" in out and "already" not in out, f"the laptop tripped the bench: {out}"
    assert any(addr != "127.0.0.1" for addr, _ in sockets), sockets


# ---- the rule (no namespaces) --------------------------------------------------------------------
OURS = str(localhost_profile_file())


@pytest.mark.parametrize("given, closed", [
    ({}, True),                                                        # amb-bench's default: LOCALHOST
    ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}, True),
    ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "OFF"}, True),
    ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_STATIC_PEERS": "127.0.0.1;localhost"}, True),
    ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}, False),              # the documented way to open it (docs/bench.md)
    ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SYSTEM_DEFAULT"}, False),
    ({"ROS_AUTOMATIC_DISCOVERY_RANGE": ""}, False),                    # rcl reads an empty value as SUBNET
    ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_STATIC_PEERS": "192.0.2.7"}, False),
    ({"ROS_STATIC_PEERS": "127.0.0.1;ctl-laptop.lab"}, False),
])
def test_network_env_closes_the_bench_unless_opened_on_purpose(given, closed):
    for inherited in ({}, {v: OURS for v in PROFILE_VARS}):             # clean, or from the Makefile
        env = network_env({"ROS_DOMAIN_ID": "7", **inherited, **given})
        assert env["ROS_DOMAIN_ID"] == "7"
        assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == given.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        assert bench_is_open(env) is not closed
        if closed:
            assert all(env[v] == OURS for v in PROFILE_VARS), env
            assert Path(OURS).is_file()
        else:
            assert not any(v in env for v in PROFILE_VARS), env


@pytest.mark.parametrize("given", [{}, {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}])
def test_network_env_keeps_a_profiles_file_of_the_users_own(given):
    for var in PROFILE_VARS:
        env = network_env({**given, var: "/home/me/my_fastdds.xml"})
        assert env[var] == "/home/me/my_fastdds.xml"
        assert not any(env.get(v) for v in PROFILE_VARS if v != var), env


def test_the_loopback_profile_is_a_fast_dds_profile_that_allows_loopback_only():
    import xml.etree.ElementTree as ET
    ns = {"f": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
    root = ET.parse(OURS).getroot()
    parts = root.findall("f:profiles/f:participant", ns)
    assert [p.get("is_default_profile") for p in parts] == ["true"]
    rtps = parts[0].find("f:rtps", ns)
    assert rtps.findtext("f:useBuiltinTransports", namespaces=ns) == "false"
    used = [t.text for t in rtps.findall("f:userTransports/f:transport_id", ns)]
    kinds = {d.findtext("f:transport_id", namespaces=ns): d for d in
             root.findall("f:profiles/f:transport_descriptors/f:transport_descriptor", ns)}
    assert [kinds[t].findtext("f:type", namespaces=ns) for t in used] == ["SHM", "UDPv4"], \
        "shared memory first: it selects local readers' locators before UDP does"
    udp = kinds[used[1]]
    assert [i.get("name") for i in udp.findall("f:interfaces/f:allowlist/f:interface", ns)] == ["127.0.0.1"]
    assert int(udp.findtext("f:maxInitialPeersRange", namespaces=ns)) >= 32


def test_a_missing_profiles_file_is_refused_before_any_node_starts(tmp_path, capsys):
    """Fast DDS reads a missing or broken profiles file as 'no file' (an error line, then its
    default transports on every interface): amb-bench refuses to start instead (bad input: one
    line, exit 2)."""
    bench = Bench(nodes=("sim_node",), env={PROFILE_VARS[0]: str(tmp_path / "gone.xml")}, out=False)
    with pytest.raises(SystemExit) as stop:
        bench.start()
    assert stop.value.code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0] == f"amb-bench: Fast DDS profiles file {tmp_path / 'gone.xml'} does not exist"
    assert bench.procs == {}
