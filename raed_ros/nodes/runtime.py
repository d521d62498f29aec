"""
What every node needs: rclpy start-up, signals, parameters, bounded waits.

Nodes install their own SIGINT / SIGTERM handlers instead of rclpy's so the
AURORA node can finish the message it is handling and write a checkpoint
before it exits. Every wait has a deadline; nothing blocks forever.
"""

import array
import contextlib
import dataclasses
import signal
import sys
import threading
import time

from raed_ros import config as config_io
from raed_ros import lifeline
from raed_ros import run_config
from raed_ros.nodes import middleware
from raed_ros.nodes import parameters
from rcl_interfaces.msg import ParameterDescriptor
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

# Nodes spin in slices of this many seconds so a stop request is seen promptly
# (a signal cannot interrupt the executor's wait).
SPIN_SLICE_S = 0.05
# The serving loops of the simulator and distraction nodes wait longer: every
# message and finished chunk wakes them anyway, and an idle wake-up costs
# ~0.5 ms of CPU here (the executor rebuilds its wait set), which at 20 Hz
# takes a few percent of a core from the run. A stop takes up to this long.
SERVE_SLICE_S = 0.25
# After waking up, wait this long before taking messages: the rest of a burst
# (a batch of commands, a chunk of results) arrives meanwhile and is taken in
# one drain, instead of one executor wake-up (~0.3 ms of CPU here) per message.
# It delays a reply by at most this much.
BURST_SETTLE_S = 0.002
# drain() takes at most this many messages of one subscription before turning
# to the next (a simulator chunk's worth).
DRAIN_ROUND = 32
YAML_NULLS = ('null', 'Null', 'NULL', '~')
RUN_SECTIONS = ('cell', 'training', 'aurora')


class StopFlag:
    """
    Set by SIGINT / SIGTERM, or when the launcher that started us is gone.

    Loops poll it between spin slices. Inside :meth:`interruptible` a signal
    also raises, so a long computation (a training) stops at once instead of
    at its end. ``parent_pid``: the process we must not outlive (the portable
    fallback of :func:`raed_ros.lifeline.die_with_parent`), checked on every
    poll.
    """

    def __init__(self, parent_pid=None):
        self._event = threading.Event()
        self.signal_name = None
        self.signum = None
        self.count = 0
        self.parent_pid = parent_pid
        self._raise = None

    def install(self):
        """Route SIGINT and SIGTERM to this flag."""
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, self._handle)
        return self

    def _handle(self, signum, _frame):
        self.signum = signum
        self.signal_name = signal.Signals(signum).name
        self.count += 1
        self._event.set()
        raising, self._raise = self._raise, None
        if raising is not None:
            raise raising(signum)

    @contextlib.contextmanager
    def interruptible(self, exception):
        """
        Within the block a stop signal raises ``exception(signum)`` where the code is.

        For code that cannot poll the flag (torch training); a stop that came
        before the block raises on entry.
        """
        if self:
            raise exception(self.signum or signal.SIGTERM)
        self._raise = exception
        try:
            yield
        finally:
            self._raise = None

    def repeated(self):
        """Return True once a second signal arrived (the user insists)."""
        return self.count > 1

    def request(self):
        """Request a stop from code (for instance when the run is done)."""
        self._event.set()

    def __bool__(self):
        """Return True once a stop was requested (or the launcher went)."""
        if not self._event.is_set() and not lifeline.parent_alive(self.parent_pid):
            self.signal_name = self.signal_name or 'parent exit'
            self._event.set()
        return self._event.is_set()


def start(args):
    """
    Initialise rclpy with our signal handling; return ``(StopFlag, executor)``.

    Started by a launcher (``raed cell``), the node gets SIGTERM from the
    kernel when the launcher dies and also stops when it sees it gone.
    """
    parent = lifeline.expected_parent()
    stop = StopFlag(parent).install()
    if parent is not None:
        lifeline.die_with_parent(parent, signal.SIGTERM)
    middleware.use_batch_profile()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    return stop, SingleThreadedExecutor()


def create_or_refuse(factory, *args):
    """
    Return ``factory(*args)``, a node; a refused parameter ends the process in one line.

    A node validates its parameters while it is built and raises ValueError
    naming the parameter (``parameter chunk_size: expected an integer, got a
    float 2.5``): that line goes to stderr, rclpy is shut down and the process
    exits with status 2, with no traceback.
    """
    try:
        return factory(*args)
    except ValueError as error:
        print(f'{factory.__name__}: error: {error}', file=sys.stderr, flush=True)
        if rclpy.ok():
            rclpy.shutdown()
        raise SystemExit(2) from None


def finish(node, executor):
    """Destroy the node and shut rclpy down, tolerating a context already shut down."""
    from raed_ros.nodes import droplog
    try:
        droplog.close_all()   # the drops counted in windows not yet over
    except Exception as error:   # noqa: B902 - a logger already gone must not stop the shutdown
        print(f'drop counts at shutdown: {error}', file=sys.stderr)
    executor.remove_node(node)
    node.destroy_node()
    if rclpy.ok():
        rclpy.shutdown()


def _section_classes(sections):
    # Imported on demand: the simulator and distraction nodes need no torch.
    classes = {}
    if 'cell' in sections:
        from raed_ros.cell import CellConfig
        classes['cell'] = CellConfig
    if 'aurora' in sections:
        from raed_ros.aurora import AuroraConfig
        classes['aurora'] = AuroraConfig
    if 'training' in sections:
        from raed_ros.models import TrainingConfig
        classes['training'] = TrainingConfig
    return classes


def _top_level_defaults():
    fields = {f.name: f.default for f in dataclasses.fields(run_config.RunConfig)}
    return {name: fields[name] for name in run_config.TOP_LEVEL}


def declare_run_parameters(node, sections=RUN_SECTIONS):
    """
    Declare the ``RunConfig`` parameters a node uses and return their values.

    Every node declares the top level (scenario, method, stochasticity, seed,
    distraction_kind) and the run-config ``sections`` it needs; the AURORA and
    distraction nodes take all three and get a full
    :class:`raed_ros.run_config.RunConfig`, the others a
    :class:`NodeRunConfig`. Parameters are dynamically typed so a YAML ``1``
    for a float field is accepted; values are then checked with the same rules
    as ``raed run`` (:mod:`raed_ros.config`).
    """
    classes = _section_classes(sections)
    defaults = _top_level_defaults()
    for name, cls in classes.items():
        defaults.update(config_io.to_parameters(cls(), prefix=name + '.'))
    flat = {}
    for name, default in defaults.items():
        node.declare_parameter(name, None if default in (None, []) else default,
                               descriptor(parameters.RUN_CONFIG.get(name, '')))
        value = node.get_parameter(name).value
        if isinstance(value, array.array):
            value = value.tolist()
        elif isinstance(value, tuple):
            value = list(value)
        if value is None and default == []:
            continue
        if default is None and value in YAML_NULLS:
            value = None   # the ROS params parser turns YAML null into the string 'null'
        flat[name] = value
    if set(sections) == set(RUN_SECTIONS):
        return run_config.from_parameters(flat)
    top = {name: flat[name] for name in run_config.TOP_LEVEL}
    top = config_io.build_dataclass(NodeRunConfig, top)
    run_config.validate_top_level(top.scenario, top.method, top.stochasticity, top.seed,
                                  top.distraction_kind)
    for name, cls in classes.items():
        setattr(top, name, config_io.build_dataclass(cls, config_io.section(flat, name),
                                                     prefix=name + '.'))
    return top


@dataclasses.dataclass
class NodeRunConfig(run_config._TopLevel):
    """The top level of a RunConfig (its fields, inherited) plus the sections a node declared."""

    cell: object = None
    aurora: object = None


def descriptor(description):
    """Return a node parameter's descriptor: dynamically typed, with its description."""
    return ParameterDescriptor(dynamic_typing=True, description=description)


def declare_node_parameters(node, defaults, program=None):
    """
    Declare node-specific parameters; return their values as a dict.

    Each value must have its default's type, except that an integer is taken
    for a float (``-p graph_wait_s:=15``, which the ROS parser reads as an
    integer, is 15.0). Declared dynamically typed, so a wrong type reaches
    this check and is refused in one line naming the parameter and the type
    (``ValueError``), not an ``InvalidParameterTypeException`` traceback.
    ``program``: the node's executable, whose descriptions
    (:data:`raed_ros.nodes.parameters.NODES`) the parameters carry.
    """
    descriptions = parameters.NODES.get(program, {})
    values = {}
    for name, default in defaults.items():
        node.declare_parameter(name, default, descriptor(descriptions.get(name, '')))
        values[name] = _parameter_value(name, node.get_parameter(name).value, default)
    return values


def _parameter_value(name, value, default):
    """Return ``value`` as the type of ``default``; ValueError naming both if it is not one."""
    kind = type(default)
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if type(value) is kind:
        return value
    raise ValueError(f'parameter {name}: expected {_TYPE_NAMES.get(kind, kind.__name__)}, '
                     f'got {_TYPE_NAMES.get(type(value), type(value).__name__)} {value!r}')


_TYPE_NAMES = {float: 'a float', int: 'an integer', bool: 'a boolean (true / false)',
               str: 'a string'}


def warn_undeclared(node):
    """
    Log parameters given to the node (params file, -p) that it does not know.

    Run-config sections a node does not declare (the simulator has no
    ``training.*``) and other nodes' own parameters are expected in a shared
    params file (one file serves the graph) and not reported.
    """
    overrides = parameter_overrides(node)
    unknown = sorted(name for name in overrides
                     if not node.has_parameter(name) and name != 'use_sim_time'
                     and name.partition('.')[0] not in RUN_SECTIONS
                     and name not in parameters.NODE_PARAMETER_NAMES)
    if unknown:
        node.get_logger().warning(f'ignoring unknown parameter(s): {", ".join(unknown)}')


def drain(subscriptions, round_size=DRAIN_ROUND):
    """
    Take and handle every message already queued on ``subscriptions``; return the count.

    The executor costs ~0.25 ms per message in these wheels (it rebuilds its
    wait set on every spin_once); a batch of 256 episodes is 1000+ messages,
    so after each spin the queues are emptied directly, ~0.05 ms a message.
    Round robin, up to ``round_size`` messages of each subscription per
    round: a long burst on one topic (a batch of commands) does not hold back
    the messages of another (the verdicts that let its episodes start).
    """
    taken = 0
    active = list(subscriptions)
    while active:
        for subscription in list(active):
            for _ in range(round_size):
                message = take_message(subscription)
                if message is None:
                    active.remove(subscription)
                    break
                subscription.callback(message)
                taken += 1
    return taken


# --- the rclpy internals the nodes use, in one place -----------------------------------
# All three are private rclpy API (Jazzy, rclpy 7.1): test/test_nodes_params.py
# (take_message, parameter_overrides) and test/test_bag_recorder.py (take_batch)
# fail when an rclpy upgrade changes them.

def take_message(subscription):
    """
    Return the next message queued on ``subscription`` (bytes if raw), or None.

    rclpy's executor takes one message per ``spin_once`` and rebuilds its
    wait set each time (~0.25 ms here); the subscription handle's
    ``take_message`` takes one directly (~0.05 ms). No public API does that.
    """
    with subscription.handle:
        result = subscription.handle.take_message(subscription.msg_type, subscription.raw)
    return None if result is None else result[0]   # (message, message info)


def take_batch(subscription, limit):
    """
    Return up to ``limit`` queued messages of ``subscription`` as ``(message, received_ns)``.

    Like :func:`take_message`, under one hold of the handle: a recorder takes
    a subscription's whole queue at once, ~10 us a message. ``received_ns``
    is when the middleware received the message (system clock, ns; 0 where
    the middleware does not say), so a message taken late keeps its time.
    """
    taken = []
    with subscription.handle:
        take = subscription.handle.take_message
        for _ in range(limit):
            result = take(subscription.msg_type, subscription.raw)
            if result is None:
                break
            taken.append((result[0], result[1].get('received_timestamp') or 0))
    return taken


def parameter_overrides(node):
    """
    Return ``{name: Parameter}`` given to ``node`` (params file, ``-p``), declared or not.

    rclpy keeps them in the private ``Node._parameter_overrides`` and has no
    public accessor for the undeclared ones.
    """
    overrides = getattr(node, '_parameter_overrides', None)
    if not isinstance(overrides, dict):
        raise RuntimeError('rclpy.node.Node._parameter_overrides is gone or no dict: '
                           'update raed_ros.nodes.runtime.parameter_overrides')
    return overrides


def spin_slice(executor, subscriptions, timeout_s=SPIN_SLICE_S, settle_s=BURST_SETTLE_S):
    """Handle what is ready (waiting up to ``timeout_s`` for something), settle, drain."""
    executor.spin_once(timeout_sec=timeout_s)
    if settle_s and subscriptions:
        time.sleep(settle_s)
    return drain(subscriptions)


def spin_until(executor, done, stop, timeout_s, subscriptions=()):
    """
    Spin until ``done()`` is true, a stop is requested or ``timeout_s`` passes.

    What queued on ``subscriptions`` while the caller took no message (a
    training, the search's tell) is handled before the first ``done()``, so
    that judges what has arrived: aurora_node's first loss check of a batch
    would otherwise see every simulator silent since before the training.
    """
    drain(subscriptions)
    deadline = time.monotonic() + timeout_s
    while not done():
        if stop or time.monotonic() > deadline or not rclpy.ok():
            return False
        spin_slice(executor, subscriptions)
    return True
