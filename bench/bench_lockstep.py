"""Lockstep benchmark: closed-loop control samples per wall second beside a bare rclpy ping-pong.

Measured in one run, interleaved (the machine's load changes from minute to minute):

* ping-pong: two processes, Float64MultiArray of the loop's sizes (6 values out, 10 back),
  reliable QoS, the ping side blocking on its own wait set (the transport sim_node and
  controller_node use); the echo side three ways (ECHOES): its own wait set, rclpy's
  SingleThreadedExecutor calling a subscription callback, and rclpy.experimental.EventsExecutor
  (C++) calling it -- the DDS round trip with nothing else in it. Each round's fastest of the
  three is the reference.
* lockstep: sim_node + controller_node as separate processes, levitated for ``--levitate``
  seconds of sim time, scripted fail (controller_node ``auto_fail_at_s``), drop for ``--drop``
  seconds; sim_node reports its loop's samples and wall time (before/after the cut). Once per
  node executor ($AMB_EXECUTOR, amb_ros.runner.EXECUTORS: what serves parameters, timers and
  diagnostics; the loop topics never pass through an executor).
* embedded: sim_node with the same controller code in-process, the same levitate-and-drop.

Targets (issue 21): levitated lockstep rate >= 80 % of the round's fastest ping-pong (issue 3
had 70 % of the wait-set ping-pong); embedded >= 5x the lockstep speed on the same
levitate-and-drop. Prints the numbers and PASS/MISS; exit code 0
either way unless a run fails (speed is measured here, never asserted in tests).
"""
from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
SUMMARY = re.compile(r"loop: (\d+) samples in ([\d.]+) s wall = ([\d.]+) samples/s"
                     r"(?: \(before the cut: (\d+) samples in ([\d.]+) s = ([\d.]+)/s; after: (\d+) samples in "
                     r"([\d.]+) s = ([\d.]+)/s\))?(?:; steady levitated: ([\d.]+) samples/s)?")


#: (ping side / sim_node, echo side / controller_node) CPU sets; None = no pinning (set in main)
CPUS = None


def _env(domain):
    return {**os.environ, "ROS_DOMAIN_ID": str(domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
            "PYTHONUNBUFFERED": "1"}


# ---- ping-pong -------------------------------------------------------------------------------
def pong(echo: str) -> int:
    """The echo side; ``echo`` one of ECHOES: its own wait set, rclpy's SingleThreadedExecutor
    calling a subscription callback, or rclpy.experimental.EventsExecutor calling it."""
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray
    from amb_ros.lockstep import LOOP_QOS, Inbox

    rclpy.init()
    node = Node("bench_pong")
    pub = node.create_publisher(Float64MultiArray, "pong", LOOP_QOS)
    out = Float64MultiArray()
    done = {"flag": False}

    def answer(msg):
        d = msg.data
        out.data = [d[0], d[1], 0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0]
        pub.publish(out)
        if d[0] < 0:
            done["flag"] = True

    if echo == "executor":
        node.create_subscription(Float64MultiArray, "ping", answer, LOOP_QOS)
        while not done["flag"]:
            rclpy.spin_once(node, timeout_sec=0.1)
    elif echo == "events":
        node.create_subscription(Float64MultiArray, "ping", answer, LOOP_QOS)
        events = EventsExecutor()
        events.add_node(node)
        while not done["flag"]:
            events.spin_once(timeout_sec=0.1)
        events.shutdown()
    else:
        inbox = Inbox(node, Float64MultiArray, "ping", LOOP_QOS)
        idle = time.monotonic()
        while not done["flag"] and time.monotonic() - idle < 60:
            msg = inbox.take(1.0)
            if msg is not None:
                idle = time.monotonic()
                answer(msg)
        inbox.close()
    node.destroy_node()
    rclpy.shutdown()
    return 0


#: echo sides of the ping-pong (see :func:`pong`)
ECHOES = ("waitset", "executor", "events")


def ping(domain, n, echo="waitset") -> float:
    """Round trips per wall second over ``n`` round trips (after a warm-up)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray
    from amb_ros.lockstep import LOOP_QOS, Inbox

    pin = (lambda: os.sched_setaffinity(0, CPUS[1])) if CPUS else None
    echoer = subprocess.Popen([sys.executable, __file__, "--pong", echo], env=_env(domain), preexec_fn=pin)
    if CPUS:
        saved = os.sched_getaffinity(0)
        os.sched_setaffinity(0, CPUS[0])
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = Node("bench_ping", context=ctx)
    pub = node.create_publisher(Float64MultiArray, "ping", LOOP_QOS)
    inbox = Inbox(node, Float64MultiArray, "pong", LOOP_QOS)
    msg = Float64MultiArray()
    try:
        def round_trip(k):
            msg.data = [float(k), k * 1e-5, 2.5, 2.5, 2.5, 2.5]
            pub.publish(msg)
            while True:
                r = inbox.take(10.0)
                if r is None:
                    raise RuntimeError("ping-pong: no answer within 10 s")
                if r.data[0] == k:
                    return
        deadline = time.monotonic() + 120
        while True:                          # discovery: until the first answer arrives
            msg.data = [0.0, 0.0, 2.5, 2.5, 2.5, 2.5]
            pub.publish(msg)
            if inbox.take(0.2) is not None:
                break
            if time.monotonic() > deadline:
                raise RuntimeError("ping-pong: the echo process never answered")
        for k in range(1, 501):
            round_trip(k)
        t0 = time.perf_counter()
        for k in range(501, 501 + n):
            round_trip(k)
        rate = n / (time.perf_counter() - t0)
        msg.data = [-1.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        pub.publish(msg)
        echoer.wait(timeout=30)
        return rate
    finally:
        if CPUS:
            os.sched_setaffinity(0, saved)
        if echoer.poll() is None:
            echoer.kill()
        inbox.close()
        node.destroy_node()
        rclpy.shutdown(context=ctx)


# ---- bench runs --------------------------------------------------------------------------------
def bench_run(domain, placement, levitate, drop, rate=None, executor=None):
    """Run sim_node (+ controller_node) through levitate-and-drop; parse sim_node's loop summary.
    ``executor``: the nodes' executor ($AMB_EXECUTOR, amb_ros.runner.EXECUTORS; None: the default)."""
    from sim_node.bringup import Bench
    sets = {"sim_node.duration_s": levitate + drop, "sim_node.controller_placement": placement}
    if rate:
        sets["sim_node.sample_rate_hz"] = rate
        sets["controller_node.sample_rate_hz"] = rate
    nodes = ("sim_node", "controller_node") if placement == "external" else ("sim_node",)
    key = "controller_node" if placement == "external" else "sim_node"
    sets[f"{key}.auto_fail_at_s"] = levitate
    affinity = {"sim_node": CPUS[0], "controller_node": CPUS[1]} if CPUS else None
    env = _env(domain)
    if executor:
        env["AMB_EXECUTOR"] = executor
    b = Bench(sets=sets, nodes=nodes, env=env, out=False, affinity=affinity)
    b.start()
    try:
        deadline = time.monotonic() + 1800
        while b.procs["sim_node"].poll() is None:
            if time.monotonic() > deadline:
                raise RuntimeError("sim_node did not finish within 30 min")
            ended = b.check()
            if ended is not None and ended[0] != "sim_node":
                raise RuntimeError(f"{ended[0]} exited with {ended[1]}: {b.procs[ended[0]].last_error()}")
            time.sleep(0.1)
        time.sleep(0.3)
        if b.procs["sim_node"].poll() != 0:
            raise RuntimeError(f"sim_node failed: {b.procs['sim_node'].last_error()}")
        text = "\n".join(b.procs["sim_node"].tail)
    finally:
        b.stop()
    m = None
    for m in SUMMARY.finditer(text):
        pass
    if m is None:
        raise RuntimeError("sim_node printed no loop summary:\n" + text)
    g = m.groups()
    out = {"samples": int(g[0]), "wall": float(g[1]), "rate": float(g[2])}
    if g[3] is not None:
        out.update(lev_samples=int(g[3]), lev_wall=float(g[4]), lev_rate=float(g[5]), drop_samples=int(g[6]),
                   drop_wall=float(g[7]), drop_rate=float(g[8]))
    out["steady_rate"] = float(g[9]) if g[9] is not None else out.get("lev_rate", out["rate"])
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--pong", choices=ECHOES, help=argparse.SUPPRESS)
    ap.add_argument("--rounds", type=int, default=4, help="interleaved repetitions (medians are reported)")
    ap.add_argument("--pings", type=int, default=5000)
    ap.add_argument("--levitate", type=float, default=0.08, help="sim s levitated before the scripted fail")
    ap.add_argument("--drop", type=float, default=0.03, help="sim s of drop after the fail request")
    ap.add_argument("--domain", type=int, default=int(os.environ.get("AMB_BENCH_DOMAIN", "197")))
    ap.add_argument("--no-pin", action="store_true", help="do not pin the two loop processes to separate CPUs")
    ap.add_argument("--spin-us", type=float, default=300.0, help="busy-poll before blocking (pinned runs only)")
    args = ap.parse_args(argv)
    if args.pong:
        return pong(args.pong)
    global CPUS
    cpus = sorted(os.sched_getaffinity(0))
    if not args.no_pin and len(cpus) >= 2:
        # both measurements alike: one process per CPU, as the two ends of a real HIL rig, and the
        # wait sets poll briefly before blocking (amb_ros.lockstep.Inbox.spin_s)
        CPUS = ({cpus[0]}, {cpus[1]})
        os.environ.setdefault("AMB_LOCKSTEP_SPIN_US", str(args.spin_us))
    else:
        os.environ.setdefault("AMB_LOCKSTEP_SPIN_US", "0")

    from amb_plant import load_parameters
    rate_hz = load_parameters().controller.sample_rate
    print(f"lockstep benchmark: {args.rounds} interleaved rounds, control rate {rate_hz:g} Hz, levitate "
          f"{args.levitate:g} s + drop {args.drop:g} s (sim), ROS_DOMAIN_ID {args.domain}, "
          f"{'CPUs ' + str(CPUS[0]) + ' / ' + str(CPUS[1]) if CPUS else 'no pinning'}, "
          f"spin {os.environ['AMB_LOCKSTEP_SPIN_US']} us (ping-pong and lockstep alike)", flush=True)
    from amb_ros.runner import EXECUTORS
    pp = {e: [] for e in ECHOES}            # round trips/s per echo side, one entry per round
    ls = {x: [] for x in EXECUTORS}         # lockstep runs per node executor
    emb = []
    for r in range(args.rounds):
        for e in ECHOES:
            pp[e].append(ping(args.domain, args.pings if e == "waitset" else args.pings // 2, echo=e))
        for x in EXECUTORS:
            ls[x].append(bench_run(args.domain, "external", args.levitate, args.drop, executor=x))
        emb.append(bench_run(args.domain, "embedded", args.levitate, args.drop))
        print(f"  round {r + 1}: ping-pong " + ", ".join(f"{e} echo {pp[e][-1]:.0f}/s" for e in ECHOES)
              + "; lockstep levitated (steady) " + ", ".join(f"{x} {ls[x][-1]['steady_rate']:.0f}/s" for x in EXECUTORS)
              + f"; embedded {emb[-1]['wall']:.2f} s wall", flush=True)
    med = statistics.median
    fastest = [max(pp[e][r] for e in ECHOES) for r in range(args.rounds)]    # per round
    best_echo = max(ECHOES, key=lambda e: med(pp[e]))
    best_exec = max(EXECUTORS, key=lambda x: med(y["steady_rate"] for y in ls[x]))
    print()
    for e in ECHOES:
        print(f"{'bare rclpy ping-pong (' + e + ' echo)':44s} {med(pp[e]):10.0f} round trips/s")
    print(f"{'fastest ping-pong of each round':44s} {med(fastest):10.0f} round trips/s (median; fastest echo: "
          f"{best_echo})")
    for x in EXECUTORS:
        lev = med(y["steady_rate"] for y in ls[x])
        ratio = med(y["steady_rate"] / q for y, q in zip(ls[x], fastest))     # paired: same round
        print(f"{'lockstep, levitated steady, ' + x + ' executor':44s} {lev:10.0f} samples/s  = {100 * ratio:.0f} % of "
              f"the round's fastest ping-pong (median of the rounds' ratios) "
              f"[target >= 80 %: {'PASS' if ratio >= 0.8 else 'MISS'}]")
    drop = med(y["drop_rate"] for y in ls[best_exec])
    whole = med(y["rate"] for y in ls[best_exec])
    speedup = med(a["wall"] / b["wall"] for a, b in zip(ls[best_exec], emb))
    print(f"{'lockstep (' + best_exec + '), during the drop':44s} {drop:10.0f} samples/s  = "
          f"{100 * drop / med(fastest):.0f} % of the fastest ping-pong")
    print(f"{'lockstep (' + best_exec + '), whole levitate-and-drop':44s} {whole:10.0f} samples/s")
    print(f"{'embedded placement, same levitate-and-drop':44s} {speedup:10.1f} x faster than lockstep "
          f"[target >= 5x: {'PASS' if speedup >= 5 else 'MISS'}]")
    return 0


if __name__ == "__main__":
    sys.exit(main())
