"""The node runner every bench node shares: one ``main()`` with the same start, stop and exit codes.

Exit codes: 0 done (duration reached, SIGINT/SIGTERM), 2 a parameter refused at start-up (one line
on stderr naming it), 3 a timeout (no controller, ``timeout_action: shutdown``), 4 a runtime
failure (the plant's integrator, ...).
"""
from __future__ import annotations

import signal
import sys
import threading

import rclpy
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from .lockstep import NAMESPACE as LS_NAMESPACE
from .rosparams import StartupError

EXIT_OK, EXIT_STARTUP, EXIT_TIMEOUT, EXIT_PLANT = 0, 2, 3, 4


def run_node(node_name: str, factory, argv=None) -> int:
    """Shared main(): init rclpy, build the node, spin services in a thread, run, exit cleanly.

    ``factory(node)`` returns an object with ``run() -> int`` (blocking) and ``stop_requested``.
    Bad parameters: one line on stderr, exit code 2.
    """
    args = sys.argv if argv is None else argv
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    app = None
    code = EXIT_OK

    stop = {"requested": False}

    def on_signal(signum, frame):
        # never raise here: an exception in the middle of rclpy/DDS calls aborts the process
        stop["requested"] = True
        if app is not None:
            app.stop_requested = True
            inbox = getattr(app, "inbox", None)
            if inbox is not None:
                inbox.stopped = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    executor = None
    spinner = None
    try:
        node = Node(node_name, namespace=LS_NAMESPACE)
        try:
            app = factory(node)
        except StartupError as exc:
            print(f"{node_name}: {exc}", file=sys.stderr, flush=True)
            return EXIT_STARTUP
        if stop["requested"]:
            return EXIT_OK
        app.stop_requested = app.stop_requested or stop["requested"]
        executor = MultiThreadedExecutor(num_threads=2)
        executor.add_node(node)
        spinner = threading.Thread(target=executor.spin, name="executor", daemon=True)
        spinner.start()
        code = app.run()
    except KeyboardInterrupt:
        code = EXIT_OK
    except TimeoutError as exc:
        print(f"{node_name}: {exc}", file=sys.stderr, flush=True)
        code = EXIT_TIMEOUT
    except RuntimeError as exc:
        print(f"{node_name}: {exc}", file=sys.stderr, flush=True)
        code = EXIT_PLANT
    finally:
        if executor is not None:
            executor.shutdown(timeout_sec=2.0)
        if spinner is not None:
            spinner.join(timeout=2.0)
        inbox = getattr(app, "inbox", None)
        if inbox is not None:
            inbox.close()
        close = getattr(app, "close", None)
        if close is not None:          # the app's own threads on the node (controller services)
            close()
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return code
