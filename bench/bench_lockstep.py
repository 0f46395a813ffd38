"""Lockstep benchmark: closed-loop control samples per wall second beside a bare rclpy ping-pong.

Measured in one run, interleaved (the machine's load changes from minute to minute):

* ping-pong: two processes, Float64MultiArray of the loop's sizes (6 values out, 10 back),
  reliable QoS, each side blocking on its own wait set (the transport sim_node and
  controller_node use) -- the DDS round trip with nothing else in it. For reference the same
  ping-pong with rclpy's executor and callbacks on the echo side is printed too.
* lockstep: sim_node + controller_node as separate processes, levitated for ``--levitate``
  seconds of sim time, scripted fail (controller_node ``auto_fail_at_s``), drop for ``--drop``
  seconds; sim_node reports its loop's samples and wall time (before/after the cut).
* embedded: sim_node with the same controller code in-process, the same levitate-and-drop.

Targets (issue 3): levitated lockstep rate >= 70 % of the ping-pong rate; embedded >= 5x the
lockstep speed on the same levitate-and-drop. Prints the numbers and PASS/MISS; exit code 0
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
def pong(executor_mode: bool) -> int:
    import rclpy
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

    if executor_mode:
        node.create_subscription(Float64MultiArray, "ping", answer, LOOP_QOS)
        while not done["flag"]:
            rclpy.spin_once(node, timeout_sec=0.1)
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


def ping(domain, n, executor_mode=False) -> float:
    """Round trips per wall second over ``n`` round trips (after a warm-up)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray
    from amb_ros.lockstep import LOOP_QOS, Inbox

    pin = (lambda: os.sched_setaffinity(0, CPUS[1])) if CPUS else None
    echo = subprocess.Popen([sys.executable, __file__, "--pong"] + (["--executor"] if executor_mode else []),
                            env=_env(domain), preexec_fn=pin)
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
        echo.wait(timeout=30)
        return rate
    finally:
        if CPUS:
            os.sched_setaffinity(0, saved)
        if echo.poll() is None:
            echo.kill()
        inbox.close()
        node.destroy_node()
        rclpy.shutdown(context=ctx)


# ---- bench runs --------------------------------------------------------------------------------
def bench_run(domain, placement, levitate, drop, rate=None):
    """Run sim_node (+ controller_node) through levitate-and-drop; parse sim_node's loop summary."""
    from sim_node.bringup import Bench
    sets = {"sim_node.duration_s": levitate + drop, "sim_node.controller_placement": placement}
    if rate:
        sets["sim_node.sample_rate_hz"] = rate
        sets["controller_node.sample_rate_hz"] = rate
    nodes = ("sim_node", "controller_node") if placement == "external" else ("sim_node",)
    key = "controller_node" if placement == "external" else "sim_node"
    sets[f"{key}.auto_fail_at_s"] = levitate
    affinity = {"sim_node": CPUS[0], "controller_node": CPUS[1]} if CPUS else None
    b = Bench(sets=sets, nodes=nodes, env=_env(domain), out=False, affinity=affinity)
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
    ap.add_argument("--pong", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--executor", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--rounds", type=int, default=4, help="interleaved repetitions (medians are reported)")
    ap.add_argument("--pings", type=int, default=5000)
    ap.add_argument("--levitate", type=float, default=0.08, help="sim s levitated before the scripted fail")
    ap.add_argument("--drop", type=float, default=0.03, help="sim s of drop after the fail request")
    ap.add_argument("--domain", type=int, default=int(os.environ.get("AMB_BENCH_DOMAIN", "197")))
    ap.add_argument("--no-pin", action="store_true", help="do not pin the two loop processes to separate CPUs")
    ap.add_argument("--spin-us", type=float, default=300.0, help="busy-poll before blocking (pinned runs only)")
    args = ap.parse_args(argv)
    if args.pong:
        return pong(args.executor)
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
    pp, ppx, ls, emb = [], [], [], []
    for r in range(args.rounds):
        pp.append(ping(args.domain, args.pings))
        ls.append(bench_run(args.domain, "external", args.levitate, args.drop))
        emb.append(bench_run(args.domain, "embedded", args.levitate, args.drop))
        ppx.append(ping(args.domain, args.pings // 2, executor_mode=True))
        print(f"  round {r + 1}: ping-pong {pp[-1]:.0f}/s (executor echo {ppx[-1]:.0f}/s); lockstep "
              f"{ls[-1]['steady_rate']:.0f}/s levitated (steady), {ls[-1]['drop_rate']:.0f}/s in the drop, "
              f"{ls[-1]['wall']:.2f} s wall; embedded {emb[-1]['wall']:.2f} s wall", flush=True)
    med = statistics.median
    p, px = med(pp), med(ppx)
    lev = med(x["steady_rate"] for x in ls)
    drop = med(x["drop_rate"] for x in ls)
    whole = med(x["rate"] for x in ls)
    speedup = med(a["wall"] / b["wall"] for a, b in zip(ls, emb))
    ratio = med(x["steady_rate"] / q for x, q in zip(ls, pp))     # paired: same round
    print()
    print(f"{'bare rclpy ping-pong (wait-set echo)':44s} {p:10.0f} round trips/s")
    print(f"{'bare rclpy ping-pong (executor echo)':44s} {px:10.0f} round trips/s")
    print(f"{'lockstep, levitated steady (closed loop)':44s} {lev:10.0f} samples/s  = {100 * ratio:.0f} % of ping-pong "
          f"(median of the rounds' ratios) "
          f"[target >= 70 %: {'PASS' if ratio >= 0.7 else 'MISS'}]")
    print(f"{'lockstep, during the drop':44s} {drop:10.0f} samples/s  = {100 * drop / p:.0f} % of ping-pong")
    print(f"{'lockstep, whole levitate-and-drop':44s} {whole:10.0f} samples/s")
    print(f"{'embedded placement, same levitate-and-drop':44s} {speedup:10.1f} x faster than lockstep "
          f"[target >= 5x: {'PASS' if speedup >= 5 else 'MISS'}]")
    return 0


if __name__ == "__main__":
    sys.exit(main())
