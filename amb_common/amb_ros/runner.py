"""The node runner every bench node shares: one ``main()`` with the same start, stop and exit codes.

Exit codes: 0 done (duration reached, SIGINT/SIGTERM), 2 a parameter refused at start-up (one line
on stderr naming it), 3 a timeout (no controller, ``timeout_action: shutdown``), 4 a runtime
failure (the plant's integrator, ...).
"""
from __future__ import annotations

import os
import signal
import sys
import threading

import rclpy
from rclpy.executors import MultiThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from .lockstep import NAMESPACE as LS_NAMESPACE
from .lockstep import NotExecuted
from .rosparams import StartupError

EXIT_OK, EXIT_STARTUP, EXIT_TIMEOUT, EXIT_PLANT = 0, 2, 3, 4

#: Environment variable choosing the executor that serves a node's parameter services, timers
#: (/diagnostics) and other executed callbacks; the loop topics and fail/restore never pass
#: through it (amb_ros.lockstep.Inbox, controller_node.trigger_server). Values: EXECUTORS.
EXECUTOR_ENV = "AMB_EXECUTOR"
EXECUTORS = ("multi_threaded", "events")
DEFAULT_EXECUTOR = "multi_threaded"


class _ExecutedView:
    """What rclpy's EventsExecutor sees of a node: its entities except those of a
    :class:`~amb_ros.lockstep.NotExecuted` group. The EventsExecutor (C++) ignores callback
    groups and would take the loop's messages and the fail/restore requests that their own
    threads wait for; rclpy's Python executors honour ``can_execute`` and need no view."""

    def __init__(self, node):
        self._node = node
        self.executor = None

    @staticmethod
    def _executed(entities):
        return [e for e in entities if not isinstance(e.callback_group, NotExecuted)]

    @property
    def subscriptions(self):
        return self._executed(self._node.subscriptions)

    @property
    def timers(self):
        return self._executed(self._node.timers)

    @property
    def clients(self):
        return self._executed(self._node.clients)

    @property
    def services(self):
        return self._executed(self._node.services)

    @property
    def waitables(self):
        return self._executed(self._node.waitables)

    @property
    def guards(self):
        return list(self._node.guards)


def executor_choice(environ=None) -> str:
    """The executor named by $AMB_EXECUTOR (default multi_threaded); a StartupError for another value."""
    value = (os.environ if environ is None else environ).get(EXECUTOR_ENV, DEFAULT_EXECUTOR)
    if value not in EXECUTORS:
        raise StartupError(f"{EXECUTOR_ENV} = {value!r}: accepted values are {', '.join(EXECUTORS)}")
    return value


def make_executor(node, kind: str):
    """The node's executor, ``kind`` one of EXECUTORS, with the node added."""
    if kind == "events":
        executor = EventsExecutor(context=node.context)
        executor.add_node(_ExecutedView(node))
    else:
        executor = MultiThreadedExecutor(num_threads=2, context=node.context)
        executor.add_node(node)
    return executor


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
        try:
            kind = executor_choice()
        except StartupError as exc:
            print(f"{node_name}: {exc}", file=sys.stderr, flush=True)
            return EXIT_STARTUP
        node = Node(node_name, namespace=LS_NAMESPACE)
        try:
            app = factory(node)
        except StartupError as exc:
            print(f"{node_name}: {exc}", file=sys.stderr, flush=True)
            return EXIT_STARTUP
        if stop["requested"]:
            return EXIT_OK
        app.stop_requested = app.stop_requested or stop["requested"]
        executor = make_executor(node, kind)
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
