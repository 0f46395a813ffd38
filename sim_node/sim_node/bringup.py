"""amb-bench: bring the bench up, trigger the drop, run the demo (no ROS install needed).

    amb-bench up [--catcher sdcb] [--no-daq] [--set sim_node.seed=3] [--params FILE] [--foxglove [PORT]]
    amb-bench fail          # == ros2 service call /amb/fail std_srvs/srv/Trigger
    amb-bench restore       # == ros2 service call /amb/restore std_srvs/srv/Trigger
    amb-bench demo          # DDCB and SDCB drops side by side, two bags under bags/, then amb-analyze
    amb-bench qualify       # ISO 14839-3/-2 qualification of the running bench's controller (hil_qualify)

``up`` starts sim_node, controller_node and daq_node as separate processes in namespace ``amb``
with one parameters file (``config/bench.yaml``, the paper's defaults), streams their logs with
a ``[node]`` prefix and stops all of them on Ctrl-C (SIGINT, then SIGTERM, then SIGKILL after
grace periods). If one node exits, it says which one, with its exit code and last error line,
and stops the others. The launch file ``launch/bench.launch.py`` starts the same nodes with the
same file for users with a ROS install.

The bench is closed to other machines by default (:func:`sim_node.network.network_env`): discovery on the machine
only (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) and Fast DDS transports on loopback and shared
memory only (``config/fastdds_localhost.xml``). ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET, or a peer in
ROS_STATIC_PEERS, opens it on purpose.
"""
from __future__ import annotations

import argparse
import ctypes
import importlib.util
import multiprocessing
import math
import os
import queue
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections import deque
from pathlib import Path

import yaml
from diagnostic_msgs.msg import DiagnosticArray

from amb_params import cli_types
from amb_params.cli_types import integer, real
from amb_params.paths import unwritable

from .graph_client import Client, RecorderWatch, recorder_verdict, refuse_if_bench_running, wait_for_recorder
from .network import PROFILE_VARS, default_params_file, network_env, network_summary, tool_shell_hint

NODES = {
    "sim_node": "sim_node.sim",
    "controller_node": "controller_node.node",
    "daq_node": "daq_node.node",
    "foxglove_bridge": "daq_node.foxglove_bridge",      # only with amb-bench up --foxglove
}

def _module_available(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):
        return False


def _die_with_parent(parent_pid: int) -> None:
    """In a forked child: SIGTERM when the parent exits (Linux prctl PR_SET_PDEATHSIG).

    The kernel ties this to the *thread* that forked: start a Bench from a thread that lives as
    long as the nodes should (the main thread, as amb-bench does).
    """
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGTERM, 0, 0, 0)          # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):
        return                                           # not Linux: best effort
    if os.getppid() != parent_pid:                       # the parent died before prctl took hold
        os._exit(1)


class NodeProcess:
    """One node as a child process, its output streamed with a prefix."""

    def __init__(self, name, cmd, env, out=None, keep=40, cpus=None):
        self.name = name
        self.cmd = cmd
        self.out = out if out is not None else sys.stdout
        self.tail: deque[str] = deque(maxlen=keep)
        parent = os.getpid()

        def setup_child():
            # own session (a terminal's Ctrl-C reaches amb-bench only, which stops the nodes in
            # order), but tied to amb-bench: if it dies (kill -9, OOM, closed terminal) the kernel
            # sends the node SIGTERM, so no orphan keeps serving /amb
            _die_with_parent(parent)
            if cpus:
                os.sched_setaffinity(0, set(cpus))
        self.proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                     bufsize=1, start_new_session=True, preexec_fn=setup_child)
        self._lock = threading.Lock()
        self.reader = threading.Thread(target=self._pump, name=f"log-{name}", daemon=True)
        self.reader.start()

    def _pump(self):
        for line in self.proc.stdout:
            line = line.rstrip("\n")
            self.tail.append(line)
            if self.out is not False:
                try:
                    print(f"[{self.name}] {line}", file=self.out, flush=True)
                except ValueError:      # output closed at interpreter exit
                    return

    def poll(self):
        return self.proc.poll()

    def signal(self, sig):
        if self.proc.poll() is None:
            try:
                self.proc.send_signal(sig)
            except ProcessLookupError:
                pass

    def last_error(self) -> str:
        for line in reversed(self.tail):
            if line.strip():
                return line.strip()
        return "(no output)"


class Bench:
    """The bench's nodes as processes: :meth:`start`, :meth:`check`, :meth:`stop`.

    ``sets`` maps 'node.param' -> value (ROS -p overrides for one node); ``nodes`` chooses which
    nodes run (default the three). ``env`` adds environment variables (ROS_DOMAIN_ID, ...); the
    nodes get them through :func:`network_env` (closed to other machines unless they open it).
    """

    def __init__(self, params_file=None, sets=None, nodes=("sim_node", "controller_node", "daq_node"),
                 env=None, out=None, namespace="/amb", affinity=None):
        self.params_file = Path(params_file) if params_file else default_params_file()
        self.sets = dict(sets or {})
        self.nodes = tuple(nodes)
        if "sim_node" in self.nodes and "daq_node" in self.nodes:
            # the plant's sample 0 waits for the recorder's truth/loop reader: its ring starts there
            self.sets.setdefault("sim_node.startup_recorders", 1)
        # closed to other machines unless env opens it on purpose (network_env, docs/bench.md "Network")
        self.env = network_env({**os.environ, **(env or {})})
        self.env["PYTHONUNBUFFERED"] = "1"
        self.out = out
        self.namespace = namespace
        self.procs: dict[str, NodeProcess] = {}
        self.affinity = dict(affinity or {})       # node -> CPUs it may run on (benchmarks)
        self.stop_signals: dict[str, int] = {}    # node -> last signal stop() sent it
        self.stop_grace = None
        self._tmp = None

    def command(self, name) -> list[str]:
        cmd = [sys.executable, "-m", NODES.get(name, name), "--ros-args", "-r", f"__ns:={self.namespace}",
               "--params-file", str(self.params_file)]
        mine = {key.partition(".")[2]: _yaml_value(value) for key, value in self.sets.items()
                if key.partition(".")[0] == name}
        if mine:
            # a second file, not -p: '-p' lands under '/**', which the file's '/**/<node>' section
            # would override; a later file with the same section wins
            if self._tmp is None:
                self._tmp = tempfile.TemporaryDirectory(prefix="amb-bench-")
            path = Path(self._tmp.name) / f"{name}.yaml"
            path.write_text(yaml.safe_dump({f"/**/{name}": {"ros__parameters": mine}}))
            cmd += ["--params-file", str(path)]
        return cmd

    def refuse_bad_files(self) -> None:
        """Exit 2 with one line when the parameters file or a Fast DDS profiles file is missing."""
        if not self.params_file.exists():
            _refuse(f"--params {str(self.params_file)!r}: the parameters file does not exist")
        missing = sorted({self.env[v] for v in PROFILE_VARS if self.env.get(v) and not Path(self.env[v]).is_file()})
        if missing:   # Fast DDS would print an error and fall back to its defaults: an open bench
            _refuse(f"Fast DDS profiles file {', '.join(missing)} does not exist")

    def start(self) -> "Bench":
        self.refuse_bad_files()
        for name in self.nodes:
            if not _module_available(NODES.get(name, name)):
                self.stop()
                raise SystemExit(f"amb-bench: {name} is not installed (module {NODES.get(name, name)} not found)")
            self.procs[name] = NodeProcess(name, self.command(name), self.env, self.out,
                                           cpus=self.affinity.get(name))
        return self

    def check(self):
        """(name, exit code) of the first node that has exited, or None."""
        for name, p in self.procs.items():
            code = p.poll()
            if code is not None:
                return name, code
        return None

    def stop(self, grace=15.0) -> dict:
        """SIGINT all, then SIGTERM, then SIGKILL; returns {name: exit code}.

        :attr:`stop_signals` then says, per node that was still running, the last signal it was
        sent (SIGTERM or SIGKILL: it did not stop on SIGINT within ``grace`` seconds).
        """
        self.stop_grace = grace
        for sig, wait in ((signal.SIGINT, grace), (signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)):
            alive = [p for p in self.procs.values() if p.poll() is None]
            if not alive:
                break
            for p in alive:
                p.signal(sig)
                self.stop_signals[p.name] = sig
            deadline = time.monotonic() + wait
            while time.monotonic() < deadline and any(p.poll() is None for p in alive):
                time.sleep(0.05)
        for p in self.procs.values():
            p.reader.join(timeout=2.0)
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None
        return {n: p.poll() for n, p in self.procs.items()}

    def ended_badly(self, codes: dict) -> dict:
        """{node: reason} for every node of ``codes`` (from :meth:`stop`) that did not end cleanly.

        Clean is exit code 0 (the nodes handle SIGINT/SIGTERM and exit 0, a recorder with its bag
        finished). Anything else is named: a non-zero exit code (with the node's last line), death
        by a signal, a node that had to be killed because it did not stop on SIGINT in time.
        """
        out = {}
        for name, code in codes.items():
            sent = self.stop_signals.get(name)
            late = ""
            if sent in (signal.SIGTERM, signal.SIGKILL):
                late = f"; it did not stop within {self.stop_grace:g} s of SIGINT and was sent {signal.Signals(sent).name}"
            if code is None:
                out[name] = "still running after SIGKILL"
            elif code < 0:
                how = signal.Signals(-code).name if -code in signal.valid_signals() else f"signal {-code}"
                why = " (before it could handle SIGINT: still starting up?)" if -code == signal.SIGINT else ""
                out[name] = f"killed by {how}{why}{late}"
            elif code > 0:
                out[name] = f"exit code {code}{late} (last line: {self.procs[name].last_error()})"
            # exit 0, after SIGTERM too: it stopped cleanly (late), not a failure
        return out

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()


def _yaml_value(v):
    """A --set value as the parameters file would hold it ('0.02' -> 0.02, 'true' -> True)."""
    if isinstance(v, str):
        try:
            return yaml.safe_load(v) if v.strip() else v
        except yaml.YAMLError:
            return v
    return v


def _refuse(text: str):
    """Bad input: one line on stderr, exit 2 (before any node starts)."""
    print(f"amb-bench: {text}", file=sys.stderr, flush=True)
    raise SystemExit(2)


def _parse_sets(items) -> dict:
    out = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        node, dot, name = key.partition(".")
        if not sep or not dot or not name:
            _refuse(f"--set {item!r} is not accepted: expected node.parameter=value, e.g. sim_node.seed=3")
        if node not in NODES:
            _refuse(f"--set {item!r} is not accepted: node {node!r} is not one of the bench's nodes "
                    f"({', '.join(NODES)})")
        out[key] = value
    return out

def cmd_trigger(service: str, args) -> int:
    t0 = time.monotonic()
    client = Client()
    recorded = None           # (taken, what) of the recorder after a cut, with a recorder on the graph
    try:
        watch = None
        if service == "fail" and not getattr(args, "no_recorder_wait", False):
            def note(text):
                print(f"amb-bench: {text}", file=sys.stderr, flush=True)
            watch = RecorderWatch(client)          # subscribed from the start: discovery runs meanwhile
            client.wait_for_service(service, args.wait)
            note(wait_for_recorder(client, args.timeout, log=note, watch=watch, since=t0))
        before = dict(watch.last) if watch is not None and watch.last is not None else None
        ok, message = client.trigger(service, timeout=args.timeout, wait_service=args.wait)
        if ok and before is not None:
            # success only for a cut the recorder took: a cut it ignored is a drop without a bag
            recorded = recorder_verdict(watch, before)
    except TimeoutError as exc:
        print(f"amb-bench: {exc}", file=sys.stderr)
        return 2
    finally:
        client.close()
    print(f"success: {str(ok).lower()}\nmessage: {message}")
    if recorded is not None:
        taken, what = recorded
        if not taken:
            print(f"amb-bench: WARNING: the power was cut, but {what}", file=sys.stderr, flush=True)
            return 1
        print(f"amb-bench: {what}", file=sys.stderr, flush=True)
    return 0 if ok else 1

# ---- up ------------------------------------------------------------------------------------------
FOXGLOVE_PORT = 8765


def _port(text: str) -> int:
    """A --foxglove PORT: an integer in [0, 65535] (0 = any free port)."""
    try:
        port = int(text)
    except ValueError:
        port = -1
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"port {text!r} is refused: accepted an integer in [0, 65535] "
                                         f"(0 = any free port)")
    return port


#: sim_node's seed range (an int32 ROS parameter)
SEED_RANGE = (0, 2**31 - 1)


def foxglove_bridge_sets(args, sets: dict) -> list[str]:
    """--foxglove [PORT] / --foxglove-address: the live view's node and its parameters (docs/bench.md, Foxglove).

    The address flag is the on-purpose switch: only with it may the server bind to an address
    that is not loopback (foxglove_bridge refuses one otherwise, like the closed DDS network).
    """
    if args.foxglove is None:
        if args.foxglove_address:
            raise SystemExit("amb-bench: --foxglove-address needs --foxglove [PORT]")
        return []
    sets["foxglove_bridge.port"] = args.foxglove
    if args.foxglove_address:
        sets["foxglove_bridge.address"] = args.foxglove_address
        sets["foxglove_bridge.open_to_network"] = True
    return ["foxglove_bridge"]


def cmd_up(args) -> int:
    if not args.stop_grace >= 0.0:
        raise SystemExit(f"amb-bench: --stop-grace {args.stop_grace!r} is out of range: accepted [0, inf) s")
    sets = _parse_sets(args.set)
    if args.catcher:
        sets["sim_node.catcher"] = args.catcher
        sets["daq_node.catcher"] = args.catcher
    nodes = ["sim_node", "controller_node"] + ([] if args.no_daq else ["daq_node"])
    nodes += foxglove_bridge_sets(args, sets)
    bench = Bench(args.params, sets, nodes)
    bench.refuse_bad_files()
    # a second bench on this domain would share the first one's loop: refuse before starting any node
    refuse_if_bench_running("amb-bench", nodes)
    stop = {"sig": None}

    def on_signal(signum, _frame):
        stop["sig"] = signum

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    print(f"amb-bench: starting {', '.join(nodes)} in namespace /amb with {bench.params_file}", flush=True)
    print(f"amb-bench: {network_summary(bench.env)}", flush=True)
    hint = tool_shell_hint(bench.env)
    if hint:
        print(f"amb-bench: {hint}", flush=True)
    bench.start()
    code = 0
    ended = None
    while stop["sig"] is None:
        ended = bench.check()
        if ended is not None:
            name, rc = ended
            if rc == 0:
                print(f"amb-bench: {name} finished (exit code 0); stopping the others", flush=True)
            else:
                print(f"amb-bench: {name} FAILED with exit code {rc}: {bench.procs[name].last_error()}; "
                      f"stopping the others", file=sys.stderr, flush=True)
                code = 1
            break
        time.sleep(0.1)
    if stop["sig"] is not None:
        print("amb-bench: stopping (Ctrl-C)", flush=True)
    codes = bench.stop(grace=args.stop_grace)
    print("amb-bench: stopped: " + ", ".join(f"{n} exit {c}" for n, c in codes.items()), flush=True)
    # whatever made us stop, a node that did not end cleanly (a bag left unfinished, a crash on
    # the way down) makes the exit code non-zero, and each one is named
    failed = ended[0] if ended is not None and ended[1] != 0 else None
    bad = {n: why for n, why in bench.ended_badly(codes).items() if n != failed}
    for name, why in bad.items():
        print(f"amb-bench: {name} did not stop cleanly: {why}", file=sys.stderr, flush=True)
    return 1 if code or bad else 0


# ---- demo ----------------------------------------------------------------------------------------
def run_recorded_drop(catcher, args, log=print) -> str:
    """One bench run: up, wait for levitation and the recorder's pre-trigger window, fail, wait for
    the DAQ's bag, down. Returns the bag."""
    sets = {"sim_node.catcher": catcher, "sim_node.seed": args.seed, "daq_node.catcher": catcher,
            "daq_node.bag_dir": str(Path(args.bags).resolve()), "daq_node.auto_trigger": True,
            "daq_node.post_trigger_s": args.after_drop}
    sets.update(_parse_sets(args.set))
    bench = Bench(args.params, sets, ("sim_node", "controller_node", "daq_node"),
                  out=sys.stdout if args.verbose else False)
    client = None
    try:
        bench.start()
        client = Client("amb_bench_demo")
        watch = RecorderWatch(client)
        sim_t = {"t": 0.0}

        def on_diag(msg):
            for s in msg.status:
                if s.name.startswith("amb/sim_node"):
                    for kv in s.values:
                        if kv.key == "sim_time_s":
                            sim_t["t"] = float(kv.value)

        client.node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)

        def check():
            ended = bench.check()
            if ended is not None:
                name, rc = ended
                raise SystemExit(f"amb-bench demo: {name} exited with code {rc}: {bench.procs[name].last_error()}")

        log(f"[{catcher}] bench up; waiting for steady levitation (restore answers once levitated)")
        ok, message = client.trigger("restore", timeout=args.timeout)
        check()
        if not ok:
            raise SystemExit(f"amb-bench demo: [{catcher}] the rotor did not levitate: {message}")
        log(f"[{catcher}] restore: {message}")
        # the cut only once the recorder's ring holds its whole pre-trigger window (a bag that
        # starts at the cut, or later, is no drop record)
        try:
            st = watch.wait_armed(args.timeout, check=check, log=lambda text: log(f"[{catcher}] {text}"))
        except TimeoutError as exc:
            raise SystemExit(f"amb-bench demo: [{catcher}] {exc}") from None
        log(f"[{catcher}] recorder armed: ring {st['buffer_from_s']:.4f}..{st['buffer_to_s']:.4f} s "
            f"(pre-trigger {st['pre_trigger_s']:g} s)")
        ok, message = client.trigger("fail", timeout=args.timeout)
        if not ok:
            raise SystemExit(f"amb-bench demo: [{catcher}] fail refused: {message}")
        log(f"[{catcher}] fail: {message}")
        deadline = time.monotonic() + args.timeout
        seen_recording = False
        last_print = time.monotonic()
        while True:
            check()
            st = watch.last or {}
            if st.get("recording"):
                seen_recording = True
            elif seen_recording or st.get("state") in ("closed", "failed"):
                if st.get("state") == "closed" and st.get("bag"):
                    window = ("its whole window" if st.get("complete") else
                              "NOT its whole window (see its custom_data covered_from_s/covered_to_s)")
                    log(f"[{catcher}] bag {st['bag']}: {st.get('written')} messages, {st.get('lost')} lost, "
                        f"holds {window}")
                    return st["bag"]
                if st.get("state") == "failed":
                    raise SystemExit(f"amb-bench demo: [{catcher}] recording failed: {st.get('error')}")
            if time.monotonic() > deadline:
                raise SystemExit(f"amb-bench demo: [{catcher}] the recording did not finish within "
                                 f"{args.timeout:g} s (wall clock)")
            if time.monotonic() - last_print > 10.0:
                last_print = time.monotonic()
                log(f"[{catcher}] drop in progress: sim t = {sim_t['t']:.3f} s")
            client.spin_for(0.2)
    finally:
        if client is not None:
            client.close()
        codes = bench.stop()
        bad = {n: c for n, c in codes.items() if c not in (0, None)}
        if bad:
            print(f"amb-bench demo: [{catcher}] nodes ended with " +
                  ", ".join(f"{n} exit {c}" for n, c in bad.items()), file=sys.stderr)


#: highest ROS_DOMAIN_ID (Linux, default port mapping)
MAX_DOMAIN_ID = 232


def _domain_id(name: str, raw) -> int:
    try:
        value = int(raw)
    except (TypeError, ValueError):
        value = -1
    if not 0 <= value <= MAX_DOMAIN_ID:
        raise ValueError(f"{name} = {raw!r} is refused: an integer 0-{MAX_DOMAIN_ID}")
    return value


def demo_domains(sdcb_domain=None, env=os.environ) -> dict[str, int]:
    """{catcher: ROS_DOMAIN_ID} of the demo's two benches, run side by side: the DDCB bench on the
    user's domain (ROS_DOMAIN_ID, default 0), the SDCB bench on ``sdcb_domain`` (--sdcb-domain;
    default the next domain, the one below at MAX_DOMAIN_ID). Two benches cannot share a domain
    (one namespace, one /clock). ValueError names a bad value."""
    own = _domain_id("ROS_DOMAIN_ID", env.get("ROS_DOMAIN_ID") or "0")
    if sdcb_domain is None:
        return {"ddcb": own, "sdcb": own + 1 if own < MAX_DOMAIN_ID else own - 1}
    other = _domain_id("--sdcb-domain", sdcb_domain)
    if other == own:
        raise ValueError(f"--sdcb-domain = {other} is refused: it must differ from ROS_DOMAIN_ID = {own} "
                         f"(the DDCB bench's)")
    return {"ddcb": own, "sdcb": other}


def _demo_bench(catcher, args, domain: int, parent_pid: int, results) -> None:
    """One demo bench in a process of its own (spawned): on ``domain``, dies with amb-bench;
    refuses a bench already on the domain, then :func:`run_recorded_drop`. Puts (catcher, bag,
    None) or (catcher, None, the exception) on ``results``."""
    _die_with_parent(parent_pid)
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    try:
        refuse_if_bench_running(f"amb-bench demo [{catcher}]", tuple(NODES))
        results.put((catcher, run_recorded_drop(catcher, args), None))
    except BaseException as exc:            # SystemExit with the message, Ctrl-C: the parent reports it
        results.put((catcher, None, exc))


def _side_by_side(args, domains: dict[str, int]) -> dict[str, str]:
    """{catcher: bag} of the demo's benches run at once; the first failure stops the other bench
    (SIGINT: it stops its nodes) and is raised."""
    spawn = multiprocessing.get_context("spawn")
    results = spawn.Queue()
    procs = {c: spawn.Process(target=_demo_bench, args=(c, args, d, os.getpid(), results), name=f"demo-{c}")
             for c, d in domains.items()}
    for p in procs.values():
        p.start()
    bags, failure = {}, None
    try:
        while len(bags) < len(procs) and failure is None:
            try:
                catcher, bag, exc = results.get(timeout=1.0)
            except queue.Empty:
                dead = [c for c, p in procs.items() if c not in bags and p.exitcode is not None]
                if dead and results.empty():
                    failure = SystemExit(f"amb-bench demo: [{dead[0]}] bench process ended with exit code "
                                         f"{procs[dead[0]].exitcode}")
                continue
            if exc is not None:
                failure = exc
            else:
                bags[catcher] = bag
    finally:
        # a bench failed: stop the other one (a Ctrl-C reached both processes already)
        for c, p in procs.items():
            if failure is not None and p.is_alive() and c not in bags:
                os.kill(p.pid, signal.SIGINT)
        for p in procs.values():
            p.join()
    if failure is not None:
        raise failure
    return bags


#: daq_node.post_trigger_s's range: the demo's recording after the cut (0 there means "until stopped",
#: which a demo that waits for the bag to close cannot use)
AFTER_DROP_RANGE_S = (0.0, 3600.0)


def check_after_drop(value: float) -> str | None:
    """None if --after-drop ``value`` (sim s) is accepted, else the one-line reason."""
    lo, hi = AFTER_DROP_RANGE_S
    if not (math.isfinite(value) and lo < value <= hi):
        return (f"amb-bench demo: --after-drop {value!r} is refused: accepted ({lo:g}, {hi:g}] s of sim time "
                f"recorded after the cut")
    return None


def cmd_demo(args) -> int:
    reason = check_after_drop(args.after_drop)
    if reason:
        print(reason, file=sys.stderr)
        return 2
    if not _module_available("daq_node.node"):
        print("amb-bench demo: daq_node is not installed: the demo needs the DAQ node to record the bags "
              "(make setup installs it)", file=sys.stderr)
        return 2
    if not _module_available("amb_daq.report"):
        print("amb-bench demo: amb_daq (the DAQ's report, amb-analyze) is not installed", file=sys.stderr)
        return 2
    # amb-analyze with this interpreter: no dependence on PATH (make demo runs .venv/bin/amb-bench)
    analyze = [sys.executable, "-m", "amb_daq.report"]
    why = unwritable(args.bags, kind="dir")
    if why:
        print(f"amb-bench demo: --bags {args.bags!r}: the bags cannot be written: {why}", file=sys.stderr)
        return 2
    try:
        domains = demo_domains(args.sdcb_domain)
    except ValueError as exc:
        print(f"amb-bench demo: {exc}", file=sys.stderr)
        return 2
    _parse_sets(args.set)                      # a bad --set: one line, exit 2, before either bench starts
    Bench(args.params, {}, ()).refuse_bad_files()
    Path(args.bags).mkdir(parents=True, exist_ok=True)
    bags = {}
    if args.sequential:
        refuse_if_bench_running("amb-bench demo", tuple(NODES))
        for catcher in ("ddcb", "sdcb"):
            bags[catcher] = run_recorded_drop(catcher, args)
    else:
        # the two drops side by side, each bench on its own domain in a process of its own (the
        # lockstep loop waits on DDS round trips: two loops share two cores well); each bag is
        # the one the sequential demo records (same seed, same lockstep samples)
        print("amb-bench demo: DDCB and SDCB benches side by side on ROS_DOMAIN_ID " +
              " and ".join(f"{domains[c]} ({c.upper()})" for c in ("ddcb", "sdcb")), flush=True)
        bags = _side_by_side(args, domains)
    cmd = analyze + [bags["ddcb"], "--compare", bags["sdcb"]]
    print("amb-bench demo: " + " ".join(cmd), flush=True)
    rc = subprocess.call(cmd)
    if rc != 0:
        print(f"amb-bench demo: amb-analyze failed with exit code {rc}", file=sys.stderr)
        return rc
    print(f"amb-bench demo: done: bags {bags['ddcb']} and {bags['sdcb']}", flush=True)
    return 0


def add_qualify_parser(sub):
    """The ``qualify`` subcommand of amb-bench (its options mirror amb-qualify's)."""
    q = sub.add_parser("qualify", help="ISO 14839-3 sensitivity and ISO 14839-2 orbit of the running bench's "
                       "controller (HIL), restore test; report")
    q.add_argument("--params", help="physics parameters YAML you expect the bench to run (checked for bad input; "
                   "the measurement uses the bench's own physics, speed and rate, and says when they differ)")
    q.add_argument("--set", action="append", metavar="KEY=VALUE", help="paper.yaml override, as --params")
    q.add_argument("--channels", default="x1,y1,x2,y2")
    q.add_argument("--json", metavar="PATH")
    q.add_argument("--report", metavar="DIR")
    q.add_argument("--amplitude", type=float, metavar="V")
    q.add_argument("--f-min-hz", type=float, default=10.0)
    q.add_argument("--f-max-hz", type=float, default=5100.0)
    q.add_argument("--resolution-hz", type=float, default=10.0)
    q.add_argument("--periods", type=int, default=2)
    q.add_argument("--settle-periods", type=int, default=1)
    q.add_argument("--no-restore", action="store_true")
    q.add_argument("--timeout", type=real(0.0, unit="wall seconds"), default=1800.0, help="wall seconds allowed per step")
    return q


def main(argv=None) -> int:
    ap = cli_types.ArgumentParser(prog="amb-bench", description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    up = sub.add_parser("up", help="start sim_node, controller_node and daq_node; Ctrl-C stops them")
    up.add_argument("--params", help="ROS parameters file (default: sim_node config/bench.yaml)")
    up.add_argument("--catcher", choices=("ddcb", "sdcb"))
    up.add_argument("--no-daq", action="store_true", help="start only sim_node and controller_node")
    up.add_argument("--set", action="append", metavar="NODE.PARAM=VALUE", help="parameter override for one node")
    up.add_argument("--foxglove", nargs="?", type=_port, const=FOXGLOVE_PORT, metavar="PORT",
                    help=f"also start the Foxglove live view (foxglove_bridge) on ws://127.0.0.1:PORT "
                         f"(default {FOXGLOVE_PORT})")
    up.add_argument("--foxglove-address", metavar="ADDRESS",
                    help="serve the live view on ADDRESS instead of loopback (opens it to other machines)")
    up.add_argument("--stop-grace", type=real(0.0, closed=True, unit="wall seconds"), default=15.0, metavar="SECONDS",
                    help="on Ctrl-C, wall seconds each node gets to stop on SIGINT before SIGTERM (then SIGKILL "
                         "5 s later); default 15")
    for name, help_ in (("fail", "cut the AMB power (/amb/fail); with daq_node on the graph, once its "
                                 "pre-trigger window is held"), ("restore", "re-levitate (/amb/restore)")):
        p = sub.add_parser(name, help=help_)
        p.add_argument("--timeout", type=real(0.0, unit="wall seconds"), default=120.0, help="wall seconds to wait for the answer")
        p.add_argument("--wait", type=real(0.0, unit="wall seconds"), default=30.0, help="wall seconds to wait for the service")
        if name == "fail":
            p.add_argument("--no-recorder-wait", action="store_true",
                           help="cut without waiting for daq_node's pre-trigger window")
    demo = sub.add_parser("demo", help="levitate, drop onto a DDCB and an SDCB (side by side), record two "
                                       "bags, analyse")
    demo.add_argument("--bags", default="bags", help="bag directory (default bags/)")
    demo.add_argument("--after-drop", type=float, default=0.5, help="recorded sim seconds after the cut")
    demo.add_argument("--seed", type=integer(*SEED_RANGE), default=0, help="sim_node's seed (0-2147483647)")
    demo.add_argument("--params", help="ROS parameters file (default: sim_node config/bench.yaml)")
    demo.add_argument("--set", action="append", metavar="NODE.PARAM=VALUE")
    demo.add_argument("--timeout", type=real(0.0, unit="wall seconds"), default=1800.0, help="wall seconds allowed per step")
    demo.add_argument("--verbose", action="store_true", help="stream the nodes' logs")
    demo.add_argument("--sequential", action="store_true",
                      help="one bench after the other on ROS_DOMAIN_ID (default: side by side, the SDCB bench "
                           "on --sdcb-domain)")
    demo.add_argument("--sdcb-domain", metavar="ID", help="ROS_DOMAIN_ID of the SDCB bench when side by side "
                      "(0-232, not ROS_DOMAIN_ID; default ROS_DOMAIN_ID + 1)")
    add_qualify_parser(sub)
    args = ap.parse_args(argv)
    # this process's own participant (fail, restore, the demo's client) follows the bench's rule
    env = network_env(os.environ)
    for key in set(os.environ) - set(env):
        del os.environ[key]
    os.environ.update(env)
    if args.cmd == "up":
        return cmd_up(args)
    if args.cmd in ("fail", "restore"):
        return cmd_trigger(args.cmd, args)
    if args.cmd == "qualify":
        # imported here: it loads the plant library (numba, scipy), which up/fail/restore do not need
        from .hil_qualify import cmd_qualify
        return cmd_qualify(args)
    return cmd_demo(args)


if __name__ == "__main__":
    sys.exit(main())
