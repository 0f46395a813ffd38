"""The process frame of daq_node's two executables (daq_node, foxglove_bridge): rclpy without its
signal handlers, SIGINT/SIGTERM as a flag the loop polls (an exception raised inside rclpy or DDS
calls would abort the process), exit code 2 with one line for a refused parameter, and a clean
shutdown that says what the node did."""
from __future__ import annotations

import signal
import sys

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions


class ParameterSetupError(RuntimeError):
    """A start-up parameter is refused: the message is the one line to print."""


class StopFlag:
    """Set by SIGINT or SIGTERM; ``name`` says which ('exit' when none came)."""

    def __init__(self):
        self.signal = None
        signal.signal(signal.SIGINT, self._on_signal)
        signal.signal(signal.SIGTERM, self._on_signal)

    def _on_signal(self, signum, _frame):
        self.signal = signum

    @property
    def set(self) -> bool:
        return self.signal is not None

    @property
    def name(self) -> str:
        return signal.Signals(self.signal).name if self.signal else "exit"


def run(name: str, factory, loop, close, args=None) -> int:
    """``factory()`` builds the node (ParameterSetupError: exit 2), ``loop(node, executor, stop)``
    runs until ``stop.set``, ``close(node)`` returns the line the shutdown log ends with."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = StopFlag()
    try:
        node = factory()
    except ParameterSetupError as exc:
        print(f"{name}: {exc}", file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        return 2
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        loop(node, executor, stop)
    finally:
        text = close(node)
        node.get_logger().info(f"shutdown ({stop.name}): {text}")
        executor.remove_node(node)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
