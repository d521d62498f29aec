"""
What every node needs: rclpy start-up, signals, parameters, bounded waits.

Nodes install their own SIGINT / SIGTERM handlers instead of rclpy's so the
AURORA node can finish the message it is handling and write a checkpoint
before it exits. Every wait has a deadline; nothing blocks forever.
"""

import array
import signal
import threading
import time

from raed_ros import run_config
from rcl_interfaces.msg import ParameterDescriptor
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

# Nodes spin in slices of this many seconds so a stop request is seen promptly.
SPIN_SLICE_S = 0.05


class StopFlag:
    """Set by SIGINT / SIGTERM; loops poll it between spin slices."""

    def __init__(self):
        self._event = threading.Event()
        self.signal_name = None

    def install(self):
        """Route SIGINT and SIGTERM to this flag."""
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, self._handle)
        return self

    def _handle(self, signum, _frame):
        self.signal_name = signal.Signals(signum).name
        self._event.set()

    def request(self):
        """Request a stop from code (for instance when the run is done)."""
        self._event.set()

    def __bool__(self):
        """Return True once a stop was requested."""
        return self._event.is_set()


def start(args):
    """Initialise rclpy with our signal handling; return ``(StopFlag, executor)``."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    return StopFlag().install(), SingleThreadedExecutor()


def finish(node, executor):
    """Destroy the node and shut rclpy down, tolerating a context already shut down."""
    executor.remove_node(node)
    node.destroy_node()
    if rclpy.ok():
        rclpy.shutdown()


def declare_run_parameters(node):
    """
    Declare every ``RunConfig`` parameter on ``node`` and return the RunConfig.

    Parameters are dynamically typed so a YAML ``1`` for a float field is
    accepted; :func:`raed_ros.run_config.from_parameters` then checks types and
    values with the same rules as ``raed run``.
    """
    defaults = run_config.RunConfig().to_parameters()
    dynamic = ParameterDescriptor(dynamic_typing=True)
    for name, default in defaults.items():
        node.declare_parameter(name, None if default in (None, []) else default, dynamic)
    flat = {}
    for name, default in defaults.items():
        value = node.get_parameter(name).value
        if isinstance(value, array.array):
            value = value.tolist()
        elif isinstance(value, tuple):
            value = list(value)
        if value is None and default == []:
            continue
        flat[name] = value
    return run_config.from_parameters(flat)


def declare_node_parameters(node, defaults):
    """Declare node-specific parameters; return their values as a dict."""
    for name, default in defaults.items():
        node.declare_parameter(name, default)
    return {name: node.get_parameter(name).value for name in defaults}


def warn_undeclared(node):
    """Log parameters given to the node (params file, -p) that it does not know."""
    overrides = getattr(node, '_parameter_overrides', {}) or {}
    unknown = sorted(name for name in overrides
                     if not node.has_parameter(name) and name != 'use_sim_time')
    if unknown:
        node.get_logger().warning(f'ignoring unknown parameter(s): {", ".join(unknown)}')


def spin_until(executor, done, stop, timeout_s):
    """Spin until ``done()`` is true, a stop is requested or ``timeout_s`` passes."""
    deadline = time.monotonic() + timeout_s
    while not done():
        if stop or time.monotonic() > deadline or not rclpy.ok():
            return False
        executor.spin_once(timeout_sec=SPIN_SLICE_S)
    return True
