"""
live_cell_node: the stand-in cell, on the wire as a real cell appears.

The pymunk cell (:class:`raed_ros.cell.live.LiveCell`) steps continuously and
speaks only the standard topics of real hardware drivers:

* takes arm commands as a joint_trajectory_controller
  (``<trajectory_controller>/joint_trajectory``, trajectory_msgs/JointTrajectory)
  and as a forward position controller (``<position_controller>/commands``,
  std_msgs/Float64MultiArray), and publishes ``joint_states``;
* publishes a camera stream, ``image`` (rgb8, ``fps`` frames per second of sim
  time, sensor-data QoS) and ``camera_info``, from a perspective camera above
  the table (:mod:`raed_ros.cell.stand_in_camera`); as a lab's camera, in
  another encoding (``camera_encoding``: YUV 4:2:2, Bayer, BGR, mono, ...) and
  with, or instead of, ``image/compressed`` (``camera_compressed``: jpeg | png,
  sensor_msgs/CompressedImage as image_transport's compressed plugin sends it);
* serves ``reset_scene`` (std_srvs/Trigger: arm home, objects back at their
  start, a new distraction drawn by the world itself with the run's
  ``stochasticity`` and ``seed``);
* publishes ``/clock`` and paces sim time at ``real_time_factor`` x wall time
  (1 = real time, 0 = as fast as it can); every other node of the graph runs
  with ``use_sim_time``.

Bad commands are logged with what was wrong and dropped; the cell runs on.
"""

import math
import sys
import time

from builtin_interfaces.msg import Time
from raed_ros.nodes import runtime, wire
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data, QoSProfile
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, CompressedImage, Image, JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

NODE_PARAMETERS = {
    'real_time_factor': 1.0,          # sim seconds per wall second; 0 = as fast as possible
    'image_width': 640,
    'image_height': 480,
    'fps': 30.0,                      # camera frames per second of sim time
    'camera_position': [2.5, -2.6, 7.0],   # table units; the table spans [0, 5] x [0, 5]
    'camera_look_at': [2.5, 2.4, 0.0],
    'camera_fov_deg': 60.0,
    'camera_frame': 'camera',
    'camera_encoding': 'rgb8',        # of `image`: any raed_ros.bridge.frames.ENCODINGS name
    'camera_compressed': '',          # '' | jpeg | png: also publish image/compressed
    'camera_raw': True,               # false: image/compressed only
    'joint_names': ['joint_1', 'joint_2', 'joint_3', 'joint_4'],
    'trajectory_controller': 'joint_trajectory_controller',
    'position_controller': 'forward_position_controller',
    'joint_state_hz': 50.0,           # of sim time
    'clock_hz': 100.0,                # /clock messages per sim second
}
# The achieved real-time factor is checked this often (wall seconds).
PACE_REPORT_S = 30.0
# When behind the pace, take commands at least every this many physics steps.
SPIN_EVERY_STEPS = 4


def sim_stamp(steps, hz):
    """Return the builtin_interfaces/Time of ``steps`` physics steps at ``hz``."""
    nanoseconds = steps * 1_000_000_000 // hz
    return Time(sec=int(nanoseconds // 1_000_000_000), nanosec=int(nanoseconds % 1_000_000_000))


def stamp_seconds(stamp):
    """Return a stamp as float seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


class LiveCellNode(Node):
    """Steps the live cell and publishes what its arm and camera drivers would."""

    def __init__(self):
        """Declare parameters, build the cell and camera, create the driver endpoints."""
        super().__init__('live_cell_node')
        from raed_ros.cell import live, stand_in_camera
        self.run = runtime.declare_run_parameters(self, sections=('cell',))
        from raed_ros.nodes.episode_bridge_node import declare_parameters
        self.params = declare_parameters(self, NODE_PARAMETERS, 'live_cell_node')
        runtime.warn_undeclared(self)
        p = self.params
        for name in ('real_time_factor', 'fps', 'joint_state_hz', 'clock_hz'):
            if not math.isfinite(p[name]) or p[name] < 0 or (p[name] == 0
                                                             and name != 'real_time_factor'):
                raise ValueError(f'{name}: must be a finite number > 0, got {p[name]}')
        self.joint_names = [str(n) for n in p['joint_names']]
        if len(self.joint_names) != len(set(self.joint_names)) or len(self.joint_names) != 4:
            raise ValueError(f'joint_names: expected 4 distinct names, got {self.joint_names}')
        self.camera = stand_in_camera.CameraModel(
            width=p['image_width'], height=p['image_height'],
            position=tuple(float(v) for v in p['camera_position']),
            look_at=tuple(float(v) for v in p['camera_look_at']), fov_deg=p['camera_fov_deg'])
        self.camera.table_corners()      # a camera that cannot see the table fails here
        self._check_camera_encoding()
        self._render = stand_in_camera.render
        self.cell = live.LiveCell(self.run.scenario, self.run.cell, self.run.stochasticity,
                                  self.run.seed, self.run.distraction_kind or None)
        self.hz = self.run.cell.hz
        self.frames = self.joint_ticks = self.clock_ticks = 0
        self.clock = self.create_publisher(Clock, '/clock', QoSProfile(depth=1))
        self.images = self.create_publisher(Image, 'image', qos_profile_sensor_data) \
            if p['camera_raw'] else None
        self.compressed = self.create_publisher(CompressedImage, 'image/compressed',
                                                qos_profile_sensor_data) \
            if p['camera_compressed'] else None
        self.infos = self.create_publisher(CameraInfo, 'camera_info', qos_profile_sensor_data)
        self.joints = self.create_publisher(JointState, 'joint_states', QoSProfile(depth=10))
        self.create_subscription(JointTrajectory, f'{p["trajectory_controller"]}/joint_trajectory',
                                 self.on_trajectory, QoSProfile(depth=10))
        self.create_subscription(Float64MultiArray, f'{p["position_controller"]}/commands',
                                 self.on_positions, QoSProfile(depth=10))
        self.reset_ns = 0          # wall clock of the latest reset (commands sent before: dropped)
        self.stale_commands = 0
        self.create_service(Trigger, 'reset_scene', self.on_reset)
        self.info = self._camera_info()
        self.get_logger().info(
            f'{self.run.scenario}: stochasticity {self.run.stochasticity}, seed '
            f'{self.run.seed}; camera {self.camera.width} x {self.camera.height} '
            f'{self._streams()} at {p["fps"]} fps; real-time factor '
            f'{p["real_time_factor"] or "max"}')

    def _check_camera_encoding(self):
        """Refuse a camera encoding or compression this camera cannot send, naming it."""
        import numpy as np
        from raed_ros.bridge import frames
        p = self.params
        encoding, compressed = p['camera_encoding'], p['camera_compressed']
        if encoding not in frames.ENCODINGS:
            raise ValueError(f'camera_encoding: expected one of {", ".join(frames.ENCODINGS)}, '
                             f'got {encoding!r}')
        if encoding in frames.YUV422 and self.camera.width % 2:
            raise ValueError(f'camera_encoding {encoding}: YUV 4:2:2 needs an even '
                             f'image_width, got {self.camera.width}')
        if compressed not in ('', 'jpeg', 'png'):
            raise ValueError(f"camera_compressed: expected '', jpeg or png, got {compressed!r}")
        if not compressed and not p['camera_raw']:
            raise ValueError('camera_raw: false needs camera_compressed (jpeg | png): the '
                             'camera would publish nothing')
        if compressed:
            try:
                frames.to_compressed(np.zeros((2, 2, 3), np.uint8), encoding, compressed)
            except ValueError as error:
                raise ValueError(f'camera_compressed {compressed}: {error}') from None

    def _streams(self):
        p = self.params
        raw = [f'image ({p["camera_encoding"]})'] if p['camera_raw'] else []
        packed = [f'image/compressed ({p["camera_compressed"]})'] if p['camera_compressed'] \
            else []
        return ' and '.join(raw + packed)

    def _camera_info(self):
        info = CameraInfo()
        info.header.frame_id = self.params['camera_frame']
        info.width, info.height = self.camera.width, self.camera.height
        info.distortion_model = 'plumb_bob'
        info.d = [0.0] * 5
        k = self.camera.intrinsics()
        info.k = k.reshape(-1).tolist()
        info.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
        info.p = [k[0, 0], 0.0, k[0, 2], 0.0, 0.0, k[1, 1], k[1, 2], 0.0, 0.0, 0.0, 1.0, 0.0]
        return info

    # --- commands -----------------------------------------------------------------
    def _ordered(self, names, values, what):
        names = list(names)
        if sorted(names) != sorted(self.joint_names):
            raise ValueError(f'{what}: joint names {names}, expected {self.joint_names}')
        values = [float(v) for v in values]
        if len(values) != len(names):
            raise ValueError(f'{what}: {len(names)} joint names but {len(values)} positions')
        ordered = [values[names.index(n)] for n in self.joint_names]
        for name, value in zip(self.joint_names, ordered):
            if not math.isfinite(value) or abs(value) > math.pi:
                raise ValueError(f'{what}: {name} target {value} outside the joint limits '
                                 f'[-pi, pi]')
        return ordered

    def sent_before_reset(self, info, what):
        """
        Return True (and count it) for an arm command published before the latest reset.

        A reset here is instant; on a real cell it is a homing routine that owns
        the arm for seconds, so a command of the last episode still in flight
        when it starts is overridden by it. Applied after the instant reset, it
        would swing the arm back towards the last episode's pose. The source
        timestamp is the publisher's wall clock (one machine, or synchronised).
        """
        sent = info.get('source_timestamp')   # rclpy's message info (a dict)
        if not sent or sent >= self.reset_ns:
            return False
        self.stale_commands += 1
        self.get_logger().debug(f'dropped a {what} sent before the reset '
                                f'({self.stale_commands} so far)')
        return True

    def on_trajectory(self, msg, info):
        """Follow a JointTrajectory (start at its stamp, now when zero); log and drop a bad one."""
        if self.sent_before_reset(info, 'joint trajectory'):
            return
        try:
            points = [(p.time_from_start.sec + p.time_from_start.nanosec * 1e-9,
                       self._ordered(msg.joint_names, p.positions, f'point {i}'))
                      for i, p in enumerate(msg.points)]
            start = stamp_seconds(msg.header.stamp) or None
            self.cell.follow(points, start)
        except ValueError as error:
            self.get_logger().warning(f'dropped joint trajectory: {error}')

    def on_positions(self, msg, info):
        """Set the joint targets now (joint_names order); log and drop a bad command."""
        if self.sent_before_reset(info, 'position command'):
            return
        try:
            self.cell.command(self._ordered(self.joint_names, msg.data, 'position command'))
        except ValueError as error:
            self.get_logger().warning(f'dropped position command: {error}')

    def on_reset(self, request, response):
        """Put the scene back at its start with this reset's own distraction."""
        distraction = self.cell.reset()
        self.reset_ns = time.time_ns()
        response.success = True
        response.message = (f'scene reset {self.cell.resets - 1}; distraction: '
                            f'{distraction.kind if distraction else "none"}')
        self.get_logger().debug(response.message)
        return response

    # --- stepping -----------------------------------------------------------------
    def step(self):
        """Advance one physics step and publish what falls due after it."""
        cell, p = self.cell, self.params
        cell.step()
        steps = cell.steps
        if steps * p['clock_hz'] >= (self.clock_ticks + 1) * self.hz:
            self.clock_ticks += 1
            self.clock.publish(Clock(clock=sim_stamp(steps, self.hz)))
        if steps * p['joint_state_hz'] >= (self.joint_ticks + 1) * self.hz:
            self.joint_ticks += 1
            names, positions, velocities = cell.joint_state()
            self.joints.publish(JointState(header=self._header(steps, ''),
                                           name=self.joint_names, position=positions,
                                           velocity=velocities))
        if steps * p['fps'] >= (self.frames + 1) * self.hz:
            self.frames += 1
            self.publish_frame(steps)

    def _header(self, steps, frame_id):
        from std_msgs.msg import Header
        return Header(stamp=sim_stamp(steps, self.hz), frame_id=frame_id)

    def publish_frame(self, steps):
        """Render the scene and publish it (``camera_encoding``, serialized; compressed too)."""
        from raed_ros.bridge import frames
        links, objects = self.cell.scene()
        rgb = self._render(self.camera, links, objects, self.cell.spec.n_objects)
        stamp = sim_stamp(steps, self.hz)
        width, height = self.camera.width, self.camera.height
        p = self.params
        if self.images is not None:
            data, step = frames.from_rgb(rgb, p['camera_encoding'])
            self.images.publish(wire.image((stamp.sec, stamp.nanosec), p['camera_frame'],
                                           height, width, p['camera_encoding'], 0, step, data))
        if self.compressed is not None:
            message = CompressedImage(header=self._header(steps, p['camera_frame']))
            message.format, message.data = frames.to_compressed(rgb, p['camera_encoding'],
                                                                p['camera_compressed'])
            self.compressed.publish(message)
        self.info.header.stamp = stamp
        self.infos.publish(self.info)


def pace_line(asked, sim_s, wall_s):
    """
    Return a warning when the cell ran below the asked real-time factor, else None.

    ``sim_s`` simulated seconds passed in ``wall_s`` wall seconds; below 90%
    of ``asked`` (0: as fast as possible, never warned) the line says both.
    """
    if asked <= 0 or wall_s <= 0:
        return None
    achieved = sim_s / wall_s
    if achieved >= 0.9 * asked:
        return None
    return (f'real_time_factor {asked:g} asked, {achieved:.2f} achieved over the last '
            f'{wall_s:.0f} s: the machine cannot step, render and publish faster (fewer fps '
            'or a smaller image helps)')


def serve(node, executor, stop):
    """Step the cell at the real-time factor until a stop; handle commands in between."""
    rtf = node.params['real_time_factor']
    dt = 1.0 / node.hz
    wall_start, sim_start = time.monotonic(), node.cell.steps
    report_wall, report_steps = wall_start, sim_start
    while not stop:
        node.step()
        now = time.monotonic()
        if now - report_wall >= PACE_REPORT_S:
            line = pace_line(rtf, (node.cell.steps - report_steps) * dt, now - report_wall)
            if line:
                node.get_logger().warning(line)
            report_wall, report_steps = now, node.cell.steps
        spun = False
        if rtf > 0:
            due = wall_start + (node.cell.steps - sim_start) * dt / rtf
            if due - time.monotonic() < -1.0:
                # Far behind (a slow machine): go on from here rather than race to catch up.
                wall_start, sim_start = time.monotonic(), node.cell.steps
            remaining = due - time.monotonic()
            while remaining > 0 and not stop:
                executor.spin_once(timeout_sec=remaining)
                spun = True
                remaining = due - time.monotonic()
        if not spun and node.cell.steps % SPIN_EVERY_STEPS == 0:
            executor.spin_once(timeout_sec=0.0)


def main(args=None):
    """Run the stand-in cell until SIGINT / SIGTERM."""
    stop, executor = runtime.start(args)
    node = runtime.create_or_refuse(LiveCellNode)
    executor.add_node(node)
    try:
        serve(node, executor, stop)
    finally:
        node.cell.close()
        runtime.finish(node, executor)
    return 0


if __name__ == '__main__':
    sys.exit(main())
