"""
``raed operator``: the person at a real cell, in a terminal.

It shows episode_bridge_node's ``cell_state`` as it changes (waiting for a
reset, running, halted, failed: the episode and what to do), and takes one
key per line: Enter (or ``r``) publishes std_msgs/Empty on ``scene_ready``,
``s [PATH]`` saves the latest camera frame as a PNG (for ``raed calibrate
--image PATH``), ``q`` quits. ``--ready`` and ``--save-frame PATH`` do one of
those and exit, for scripts and buttons. A scene_ready sent before the bridge
asks is kept by the bridge (unless an episode is moving).

The node takes the bridge's topic names: run it in the bridge's namespace
(``--namespace``) or remap with ``--ros-args -r``.
"""

import pathlib
import select
import sys
import time

from raed_ros.contract import topics
from raed_ros.nodes import qos, runtime

MATCH_WAIT_S = 10.0     # --ready: wait this long for the bridge's scene_ready subscription
FRAME_WAIT_S = 10.0     # --save-frame / s: wait this long for a camera frame


def add_arguments(parser):
    """Register the options of ``raed operator``."""
    parser.add_argument('--namespace', default='', help="the bridge's namespace")
    parser.add_argument('--ready', action='store_true',
                        help='publish one scene_ready (when the bridge listens) and exit')
    parser.add_argument('--save-frame', metavar='PATH',
                        help='save one camera frame (image) as a PNG and exit')
    parser.add_argument('--image-topic', default='image',
                        help='the camera stream to save frames from (default: image)')


def describe(values, message):
    """Return one line for a cell_state: the state, its episode, and what to do."""
    line = f'[{values.get("state", "?")}] {message}'
    if values.get('held') not in (None, '', '0'):
        line += f' ({values["held"]} episode(s) held'
        if values.get('pace_s'):
            line += f', {float(values["pace_s"]):.1f} s each'
        line += ')'
    if values.get('action'):
        line += f'\n  -> {values["action"]}'
    return line


def save_png(image, path):
    """Write a sensor_msgs/Image as a PNG (RGB order kept); return the path."""
    import cv2
    from raed_ros.bridge import frames
    rgb = frames.to_rgb(image.height, image.width, image.encoding, image.is_bigendian,
                        image.step, image.data)
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
        raise OSError(f'could not write {path}')
    return path


class Operator:
    """The node's endpoints and what it saw."""

    def __init__(self, node, image_topic):
        """Subscribe cell_state and the camera; publish scene_ready."""
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.qos import qos_profile_sensor_data
        from sensor_msgs.msg import Image
        from std_msgs.msg import Empty
        self.node = node
        self.ready = node.create_publisher(Empty, 'scene_ready', 10)
        self.empty = Empty
        self.state = None
        self.shown = None
        self.image = None
        node.create_subscription(DiagnosticArray, topics.CELL_STATE, self.on_state, qos.LATCHED)
        node.create_subscription(Image, image_topic, self.on_image, qos_profile_sensor_data)

    def on_state(self, msg):
        """Keep the latest cell_state."""
        if msg.status:
            status = msg.status[0]
            self.state = ({kv.key: kv.value for kv in status.values}, status.message)

    def on_image(self, msg):
        """Keep the latest camera frame."""
        self.image = msg

    def show(self, out=sys.stdout):
        """Print the state when it changed (what it says, not its held count or pace)."""
        if self.state is None:
            return
        values, message = self.state
        key = (values.get('state'), values.get('episode'), message, values.get('action'))
        if key != self.shown:
            self.shown = key
            print(describe(values, message), file=out, flush=True)

    def send_ready(self):
        """Publish one scene_ready."""
        self.ready.publish(self.empty())


def main(args):
    """Run the operator's terminal (or one --ready / --save-frame); return an exit status."""
    import rclpy
    stop, executor = runtime.start(None)
    node = rclpy.create_node('raed_operator', namespace=args.namespace or None)
    executor.add_node(node)
    operator = Operator(node, args.image_topic)
    try:
        if args.ready:
            if not runtime.spin_until(executor, lambda: operator.ready.get_subscription_count()
                                      > 0, stop, MATCH_WAIT_S):
                print(f'raed operator: error: nobody subscribes {operator.ready.topic_name} '
                      f'within {MATCH_WAIT_S:g} s (is episode_bridge_node running with reset: '
                      'operator?)', file=sys.stderr)
                return 1
            operator.send_ready()
            runtime.spin_until(executor, lambda: False, stop, 0.5)   # let it go out
            print('scene_ready sent')
            return 0
        if args.save_frame:
            return save_frame(executor, operator, args.save_frame, stop)
        return interactive(executor, operator, stop)
    finally:
        runtime.finish(node, executor)


def save_frame(executor, operator, path, stop):
    """Wait for a camera frame and save it; return an exit status."""
    operator.image = None
    if not runtime.spin_until(executor, lambda: operator.image is not None, stop, FRAME_WAIT_S):
        print(f'raed operator: error: no camera frame within {FRAME_WAIT_S:g} s', file=sys.stderr)
        return 1
    try:
        saved = save_png(operator.image, path)
    except (ValueError, OSError) as error:
        print(f'raed operator: error: {error}', file=sys.stderr)
        return 1
    print(f'saved {saved} ({operator.image.width} x {operator.image.height}); '
          f'raed calibrate --image {saved}')
    return 0


def interactive(executor, operator, stop):
    """Show cell_state and take Enter / r, s [PATH], q from stdin until q, EOF or a signal."""
    print('raed operator: Enter = scene ready, s [PATH] = save a camera frame, q = quit',
          flush=True)
    while not stop:
        executor.spin_once(timeout_sec=0.1)
        operator.show()
        readable, _, _ = select.select([sys.stdin], [], [], 0)
        if not readable:
            continue
        line = sys.stdin.readline()
        if not line:            # end of input
            return 0
        command = line.strip()
        if command in ('', 'r'):
            operator.send_ready()
            print('scene_ready sent', flush=True)
        elif command == 'q':
            return 0
        elif command.split()[0] == 's':
            parts = command.split(maxsplit=1)
            path = parts[1] if len(parts) > 1 else time.strftime('frame-%Y%m%d-%H%M%S.png')
            save_frame(executor, operator, path, stop)
        else:
            print(f'unknown command {command!r}: Enter, r, s [PATH] or q', flush=True)
    return 0
