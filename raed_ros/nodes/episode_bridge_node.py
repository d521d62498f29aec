"""
episode_bridge_node: the episode contract on top of a camera and a ros2_control arm.

It speaks simulator_node's ``controller_targets`` -> ``observation`` contract
(stamps = episode ids), so aurora_node does not change, and drives real
drivers underneath. One episode at a time, in the order the commands came:

0. **Preflight**, once, before the first arm command (``preflight``): the arm's
   controller topic has a subscriber, camera_info and a frame are there, the
   frame's encoding is supported, its size agrees with camera_info and with the
   calibration (the same aspect is rescaled, other intrinsics are re-derived
   through ``corners_camera_k``), the table corners lie in the frame, the
   controller range fits the joint limits, and (after the first reset) every
   object of interest is seen. A failure is one error naming the parameter to
   fix, state ``failed``, exit status 2: no arm command is sent.
1. **Refusals first**: a controller whose targets the arm cannot follow
   (:mod:`raed_ros.bridge.arm`) is refused before any reset, with ``retry``
   false on ``episode_status``: aurora_node never re-sends it.
2. **Reset** (``reset``): ``service`` calls std_srvs/Trigger ``reset_service``;
   ``operator`` waits for std_msgs/Empty on ``scene_ready`` (one sent early, while
   no episode moves, is kept); ``none`` goes straight on.
3. **Act** (``arm_interface``): ``joint_trajectory`` sends one
   trajectory_msgs/JointTrajectory to ``<controller>/joint_trajectory`` (a point
   per stage; stamp 0, start on receipt, unless ``trajectory_start: stamped``);
   ``forward_position`` streams std_msgs/Float64MultiArray steps to
   ``<controller>/commands`` at ``command_rate_hz``, none faster than
   ``max_joint_speed`` (:mod:`raed_ros.bridge.commands`). Every command names
   every joint of ``controller_joints``, the undriven ones at ``held_positions``.
   ``joint_states`` must show the arm moving within ``arm_timeout_s``.
4. **Observe**: camera frames (``image``, sensor-data QoS, any supported
   encoding and size; or ``image/compressed``, jpeg / png, with
   ``image_transport: compressed``) within the episode window are mapped onto the table by the
   homography of ``table_corners_px`` and segmented by colour
   (:mod:`raed_ros.bridge`): the snapshot at the end (object arrangement) or the
   long exposure over the window (air hockey).
5. **Report**: the observation goes out with the command's stamp, and with
   ``ground_truth: camera`` the camera's ground truth on ``ground_truth``. A
   failed episode (reset, arm, camera) gets a DiagnosticArray on
   ``episode_status`` naming the id and the reason; aurora_node re-sends it.
   ``max_consecutive_failures`` failures in a row with the same cause halt the
   cell: state ``halted``, no further arm command, every episode refused;
   aurora_node ends the run with its checkpoint.

``cell_state`` (latched, on every change and every ``state_period_s``) says
what the cell does, for an operator (``raed operator``) and for aurora_node:
the episodes it holds (not re-sent while it works on them) and its pace.

Timeouts count wall-clock seconds (a stopped clock or camera must not hang the
batch); stage times and frame stamps are the ROS clock (``use_sim_time`` with
the stand-in cell). A clock that jumps back (a restarted cell) fails the episode
in progress, with one message, and the next one runs on the new clock.
"""

import collections
import math
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from raed_ros.contract import topics
from raed_ros.nodes import convert, droplog, qos, runtime, wire
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, Image, JointState, PointCloud2
from std_msgs.msg import Empty, Float64MultiArray
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

NODE_PARAMETERS = {
    'reset': 'service',                    # service | operator | none
    'reset_service': 'reset_scene',
    'reset_timeout_s': 10.0,               # service call, or the operator's scene_ready
    'operator_timeout_s': 300.0,
    'arm_interface': 'joint_trajectory',   # joint_trajectory | forward_position
    'controller': '',                      # '': DEFAULT_CONTROLLERS[arm_interface]
    'joint_names': ['joint_1', 'joint_2', 'joint_3', 'joint_4'],
    'joint_lower': [-math.pi] * 4,
    'joint_upper': [math.pi] * 4,
    'controller_mapping': 'joint_limits',  # joint_limits | paper (raed_ros.bridge.arm)
    'controller_joints': [],               # the controller's joints, in order; []: joint_names
    'held_positions': [],                  # one per controller joint not in joint_names
    'max_joint_speed': 2.0,                # rad/s, averaged over a stage
    'command_rate_hz': 50.0,               # forward_position: steps per second
    'trajectory_start': 'receipt',         # receipt (stamp 0) | stamped (now + start_lead_s)
    'arm_timeout_s': 5.0,                  # the arm must move within this (wall clock)
    'motion_tolerance': 0.01,              # rad: this much joint motion counts as moving
    'start_lead_s': 0.2,                   # trajectory_start: stamped, after now (ROS clock)
    'camera_timeout_s': 5.0,               # no frame for this long fails the episode
    'image_transport': 'raw',              # raw (image) | compressed (image/compressed)
    'table_corners_px': [0.0] * 8,         # all 0: the stand-in camera's own corners
    'corners_image_size': [640, 480],      # the image size the corners were taken in
    'corners_camera_k': [],                # camera_info k at calibration; []: unknown
    'object_hsv': [],                      # [] = the stand-in's colours (raed_ros.bridge.table)
    'interest_hsv': [],
    'ground_truth': 'none',                # none | camera
    'moved_threshold': 0.02,               # table units, camera ground truth
    'camera_frame': 'camera',
    'table_frame': 'table',
    'observation_encoding': '32FC1',
    'preflight': True,
    'preflight_timeout_s': 30.0,           # from the first command: arm, camera_info, frames
    'max_consecutive_failures': 3,         # same cause in a row: halt; 0: never
    'state_period_s': 2.0,                 # cell_state at least this often
}
DEFAULT_CONTROLLERS = {'joint_trajectory': 'joint_trajectory_controller',
                       'forward_position': 'forward_position_controller'}
RESET_MODES = ('service', 'operator', 'none')
TRAJECTORY_STARTS = ('receipt', 'stamped')
TRANSPORTS = ('raw', 'compressed')
REMEMBERED_EPISODES = 100_000
# A joint_states stamp this far ahead of our clock (sim time lagging under load)
# still dates the trajectory; further ahead it is another clock and ignored.
MAX_CLOCK_LEAD_S = 2.0
# The ROS clock going back by more than this is a jump (a restarted cell).
CLOCK_JUMP_S = 1.0
# Per-cause camera warnings: one line, then one per window with a count.
CAMERA_LOG_WINDOW_S = 10.0


class Episode:
    """The episode in progress: what was asked, where it stands, its deadlines."""

    def __init__(self, episode_id, controller, points):
        self.id = episode_id
        self.controller = controller
        self.points = points          # stage points, checked from the home pose
        self.phase = 'reset'
        self.deadline = None          # wall clock, for the current phase
        self.future = None
        self.window = None
        self.stream = None            # forward_position: the command stream
        self.start_angles = None
        self.moved = False
        self.last_frame = None        # wall clock of the latest frame during the episode
        self.start_s = None
        self.start_wall = None
        self.reset_done = None        # wall clock; targets are checked from a later joint_states
        self.reset_clock = None       # our clock then: the pose must be stamped after it


class Frame:
    """
    One camera frame, a sensor_msgs/Image or an image_transport CompressedImage.

    Pixels are decoded on demand and once: most frames fall outside the
    episode window and are never decoded. A compressed frame's size comes from
    its JPEG / PNG header.
    """

    def __init__(self, msg, compressed):
        from raed_ros.bridge import frames
        self.msg, self.compressed = msg, compressed
        self.stamp_s = _seconds(msg.header.stamp)
        self._rgb = None
        if compressed:
            self.encoding = msg.format
            self.width, self.height = frames.compressed_size(bytes(msg.data)) or (0, 0)
        else:
            self.encoding, self.width, self.height = msg.encoding, msg.width, msg.height

    def rgb(self):
        """Return the RGB pixels; UnsupportedEncoding or ValueError saying what is wrong."""
        from raed_ros.bridge import frames
        if self._rgb is None:
            msg = self.msg
            if self.compressed:
                self._rgb = frames.compressed_to_rgb(msg.format, bytes(msg.data))
                self.height, self.width = self._rgb.shape[:2]
            else:
                self._rgb = frames.to_rgb(msg.height, msg.width, msg.encoding,
                                          msg.is_bigendian, msg.step, msg.data)
        return self._rgb


class Fatal(Exception):
    """A configuration error found by the preflight: the node stops, no arm command sent."""


def declare_parameters(node, defaults, program='episode_bridge_node'):
    """
    Declare node parameters with dynamic typing; return their values as a dict.

    A lab's YAML writes ``10`` for a float and ``[0, 0, ...]`` for a float list;
    typed declarations would refuse both. Lists come back as lists (an unset
    empty list as ``[]``), numbers keep the type of their default's kind.
    ``program``: the node's executable, whose descriptions
    (:data:`raed_ros.nodes.parameters.NODES`) the parameters carry.
    """
    import array
    from raed_ros.nodes import parameters
    descriptions = parameters.NODES.get(program, {})
    values = {}
    for name, default in defaults.items():
        node.declare_parameter(name, default if default != [] else None,
                               runtime.descriptor(descriptions.get(name, '')))
        value = node.get_parameter(name).value
        if value is None and default == []:
            value = []
        if isinstance(value, (array.array, tuple)):
            value = list(value)
        if isinstance(default, float) and isinstance(value, int) \
                and not isinstance(value, bool):
            value = float(value)
        if isinstance(default, list) and not isinstance(value, list) or \
                not isinstance(default, list) and type(value) is not type(default):
            raise ValueError(f'{name}: expected a {type(default).__name__}, got {value!r}')
        values[name] = value
    return values


def _seconds(stamp):
    return stamp.sec + stamp.nanosec * 1e-9


class EpisodeBridgeNode(Node):
    """Runs controller targets on a camera + arm cell, one episode at a time."""

    def __init__(self):
        """Declare parameters, check them, and create the contract and driver endpoints."""
        super().__init__('episode_bridge_node')
        from raed_ros.bridge import arm, commands, table
        from raed_ros.cell import scenario_spec
        self.run = runtime.declare_run_parameters(self, sections=('cell',))
        self.params = p = declare_parameters(self, NODE_PARAMETERS)
        runtime.warn_undeclared(self)
        self.spec = scenario_spec(self.run.scenario)
        interfaces = tuple(DEFAULT_CONTROLLERS)
        for name, allowed in (('reset', RESET_MODES), ('arm_interface', interfaces),
                              ('image_transport', TRANSPORTS),
                              ('ground_truth', ('none', 'camera')),
                              ('controller_mapping', arm.MAPPINGS),
                              ('trajectory_start', TRAJECTORY_STARTS),
                              ('observation_encoding', convert.OBSERVATION_ENCODINGS)):
            if p[name] not in allowed:
                raise ValueError(f'{name}: expected one of {allowed}, got {p[name]!r}')
        for name in ('command_rate_hz', 'preflight_timeout_s', 'state_period_s'):
            if not p[name] > 0:
                raise ValueError(f'{name}: must be > 0, got {p[name]}')
        if p['max_consecutive_failures'] < 0:
            raise ValueError(f'max_consecutive_failures: must be >= 0 (0: never halt), got '
                             f'{p["max_consecutive_failures"]}')
        if p['corners_camera_k'] and len(p['corners_camera_k']) != 9:
            raise ValueError('corners_camera_k: expected the 9 numbers of camera_info k at '
                             f'calibration (or []), got {p["corners_camera_k"]}')
        self.limits = arm.ArmLimits(tuple(str(n) for n in p['joint_names']),
                                    tuple(p['joint_lower']), tuple(p['joint_upper']),
                                    p['max_joint_speed'])
        self.joints = commands.ControllerJoints.from_parameters(
            self.limits.joint_names, p['controller_joints'], p['held_positions'])
        self._plan = arm.plan
        self.view = self._table_view(table)
        self.views = {self.view.image_size: self.view}
        self.queue = collections.OrderedDict()      # episode id -> controller
        self.done = collections.OrderedDict()
        self.current = None
        self.camera_info = None
        self.latest_image = None          # (wall clock, raw Image) of the latest frame
        self.joint_positions = None
        self.joint_wall = None            # wall clock of the latest joint_states
        self.joint_stamp_s = None         # ... and its stamp
        self.clock_s = None               # the ROS clock at the last look (jumps back)
        self.logs = droplog.DropLog(self.get_logger(), burst=1, window_s=CAMERA_LOG_WINDOW_S)
        self.preflight_done = not p['preflight']
        self.preflight_deadline = None
        self.scene_checked = not p['preflight']
        self.fatal = None                 # a preflight failure: the node stops
        self.halted = None                # a persistent fault: no more arm commands
        self.streak = (None, 0)           # (cause, failures in a row)
        self.pace = None                  # wall seconds per finished episode (smoothed)
        self.real_time_factor = None      # ROS seconds per wall second, last episode
        self.finished = 0
        self.resends_held = 0             # commands for episodes already held
        self.state = None
        self.state_sent = 0.0
        self.observations = self.create_publisher(Image, topics.OBSERVATION, qos.EPISODE)
        self.truths = (self.create_publisher(PointCloud2, topics.GROUND_TRUTH, qos.EPISODE)
                       if p['ground_truth'] == 'camera' else None)
        self.status = self.create_publisher(DiagnosticArray, topics.EPISODE_STATUS, qos.EPISODE)
        self.states = self.create_publisher(DiagnosticArray, topics.CELL_STATE, qos.LATCHED)
        self.controller = p['controller'] or DEFAULT_CONTROLLERS[p['arm_interface']]
        if p['arm_interface'] == 'joint_trajectory':
            self.arm = self.create_publisher(JointTrajectory,
                                             f'{self.controller}/joint_trajectory',
                                             QoSProfile(depth=10))
        else:
            self.arm = self.create_publisher(Float64MultiArray, f'{self.controller}/commands',
                                             QoSProfile(depth=10))
        self.reset_client = self.create_client(Trigger, p['reset_service']) \
            if p['reset'] == 'service' else None
        self.scene_ready = False
        if p['reset'] == 'operator':
            self.create_subscription(Empty, 'scene_ready', self.on_scene_ready, 10)
        sensor = QoSProfile(depth=60, reliability=ReliabilityPolicy.BEST_EFFORT)
        if p['image_transport'] == 'compressed':
            from sensor_msgs.msg import CompressedImage
            self.image_sub = self.create_subscription(
                CompressedImage, 'image/compressed',
                lambda msg: self.on_frame(Frame(msg, compressed=True)), sensor)
        else:
            self.image_sub = self.create_subscription(Image, 'image', self.on_image, sensor,
                                                      raw=True)
        self.create_subscription(CameraInfo, 'camera_info', self.on_camera_info, sensor)
        self.create_subscription(JointState, 'joint_states', self.on_joint_state,
                                 QoSProfile(depth=10))
        self.command_sub = self.create_subscription(
            JointState, topics.CONTROLLER_TARGETS, self.on_command, qos.EPISODE, raw=True)
        self.get_logger().info(
            f'{self.run.scenario}: reset {p["reset"]}, arm {p["arm_interface"]} on '
            f'{self.controller} ({len(self.joints.names)} joints, controller mapping '
            f'{p["controller_mapping"]}), ground truth {p["ground_truth"]}')
        self.publish_state('preflight' if p['preflight'] else 'idle',
                           'waiting for the first command')

    def _table_view(self, table):
        p = self.params
        if any(p['table_corners_px']):
            corners = table.table_corners(p['table_corners_px'])
            size = tuple(int(v) for v in p['corners_image_size'])
        else:
            from raed_ros.cell.stand_in_camera import CameraModel
            self.get_logger().warning('table_corners_px not set: using the corners of the '
                                      'stand-in camera (a real camera needs raed calibrate)')
            camera = CameraModel()
            corners, size = camera.table_corners(), (camera.width, camera.height)
        if len(size) != 2 or min(size) < 1:
            raise ValueError(f'corners_image_size: expected [width, height], got {size}')
        objects = table.hsv_boxes(p['object_hsv'] or table.DEFAULT_OBJECT_HSV, 'object_hsv')
        interest = table.hsv_boxes(p['interest_hsv']
                                   or table.DEFAULT_INTEREST_HSV[self.run.scenario],
                                   'interest_hsv')
        if p['ground_truth'] == 'camera' and len(interest) != self.spec.n_objects:
            raise ValueError(f'interest_hsv: {self.run.scenario} has {self.spec.n_objects} '
                             f'object(s) of interest, got {len(interest)} HSV box(es)')
        return table.TableView(corners, size, objects, interest)

    # --- inputs -------------------------------------------------------------------
    def on_command(self, msg):
        """Queue a valid controller target; log and drop a bad or duplicate one."""
        try:
            episode_id, controller = convert.joint_state_to_controller(
                msg, self.spec.controller_dim)
            if episode_id in self.queue or (self.current is not None
                                            and self.current.id == episode_id):
                # aurora_node re-sent an episode this node still holds (it waits
                # on cell_state's pace; an older one did not): it runs once.
                self.resends_held += 1
                return
            if episode_id in self.done:
                raise ValueError(f'duplicate episode id {episode_id} (already reported)')
        except ValueError as error:
            self.logs.drop('controller target', error)
            return
        if self.halted is not None:
            self.fail_id(episode_id, f'halted: {self.halted}', retry=False)
            return
        self.queue[episode_id] = controller
        if self.preflight_deadline is None and not self.preflight_done:
            self.preflight_deadline = time.monotonic() + self.params['preflight_timeout_s']

    def on_scene_ready(self, _msg):
        """Note that the operator has reset the scene (kept unless an episode is moving)."""
        episode = self.current
        if episode is not None and episode.phase in ('joints', 'act'):
            self.get_logger().warning(f'scene_ready while episode {episode.id} runs: ignored '
                                      '(reset when cell_state says waiting_for_reset)')
            return
        self.scene_ready = True

    def on_camera_info(self, msg):
        """Remember the latest camera_info (frame size changes are checked against it)."""
        self.camera_info = msg

    def on_joint_state(self, msg):
        """Track the arm's joint positions (by name) and whether it moved this episode."""
        names = list(msg.name)
        try:
            positions = [float(msg.position[names.index(n)]) for n in self.limits.joint_names]
        except (ValueError, IndexError):
            return   # a joint_states of other joints (a gripper ...) is no concern of ours
        self.joint_positions = positions
        self.joint_wall = time.monotonic()
        self.joint_stamp_s = _seconds(msg.header.stamp)
        episode = self.current
        if episode is not None and episode.phase == 'act' and episode.start_angles is not None:
            motion = max(abs(a - b) for a, b in zip(positions, episode.start_angles))
            if motion > self.params['motion_tolerance']:
                episode.moved = True

    def on_image(self, data):
        """Read a raw camera frame (serialized) and take it."""
        try:
            image = wire.read_image(data)
        except ValueError as error:
            self.logs.drop('camera frame', error)
            return
        self.on_frame(Frame(image, compressed=False))

    def on_frame(self, frame):
        """Feed a camera frame of the episode window to the window; drop the rest."""
        from raed_ros.bridge import frames
        self.latest_image = (time.monotonic(), frame)
        episode = self.current
        if episode is None or episode.window is None:
            return
        stamp = frame.stamp_s
        window = episode.window
        if window.frames == 0 and stamp > window.end_s + max(1.0, window.end_s - window.start_s):
            # A camera on another clock (wall stamps, the bridge on sim time, or back).
            self.fail(episode, f'camera: frame stamped {stamp:.3f} s, far after the episode '
                      f'window {window.start_s:.3f}-{window.end_s:.3f} s of the ROS clock '
                      '(use_sim_time the same for camera and bridge?)')
            return
        if stamp >= window.start_s - 1.0:
            # Only frames of the window count as the camera being there: frames
            # stamped long before it (another clock) end in a camera timeout.
            episode.last_frame = time.monotonic()
        if not window.wants(stamp):
            return
        try:
            rgb = frame.rgb()
        except frames.UnsupportedEncoding as error:
            self.logs.say(f'encoding {frame.encoding}', f'camera: {error}')
            self.fail(episode, f'camera: unsupported encoding {frame.encoding!r}')
            return
        except ValueError as error:
            self.logs.drop('camera frame', error)
            return
        view = self._view_for(frame.width, frame.height)
        if view is None:
            return
        episode.window.view = view
        episode.window.add(stamp, rgb)
        if episode.window.complete:
            self.report(episode)

    def derive_view(self, width, height):
        """
        Return the table view for frames of this size, or raise ValueError saying what to set.

        The calibration's size: as calibrated. Another size: with
        ``corners_camera_k`` and camera_info's k the corners move through the
        intrinsics; without, only a pure resize (the same aspect) is safe.
        """
        calibrated = self.view.image_size
        if (width, height) == calibrated:
            view = self.view
        else:
            k_then = self.params['corners_camera_k']
            k_now = list(self.camera_info.k) if self.camera_info is not None else []
            if k_then and any(k_now):
                view = self.view.for_intrinsics(k_then, k_now, width, height)
            elif abs(width * calibrated[1] - height * calibrated[0]) <= max(calibrated):
                view = self.view.for_size(width, height)
            else:
                raise ValueError(
                    f'camera frames are {width} x {height} but table_corners_px were taken at '
                    f'{calibrated[0]} x {calibrated[1]}, another aspect: calibrate again at '
                    f'{width} x {height} (raed calibrate; set table_corners_px and '
                    'corners_image_size), or set corners_camera_k to the camera_info k of '
                    'the calibration')
        if not view.inside(width, height):
            raise ValueError(f'table_corners_px: the table corners '
                             f'{view.corners.round(1).tolist()} lie outside the '
                             f'{width} x {height} frame')
        return view

    def _view_for(self, width, height):
        """Return the table view for frames of this size, re-read from camera_info if new."""
        view = self.views.get((width, height))
        if view is not None:
            return view
        info = self.camera_info
        if info is None or (info.width, info.height) != (width, height):
            said = 'none yet' if info is None else f'{info.width} x {info.height}'
            self.logs.say(f'size {width}x{height}',
                          f'camera frame {width} x {height}, calibrated at '
                          f'{self.view.image_size[0]} x {self.view.image_size[1]} and '
                          f'camera_info says {said}: frames dropped until camera_info matches')
            return None
        try:
            view = self.derive_view(width, height)
        except ValueError as error:
            self.logs.say(f'view {width}x{height}', f'camera: {error}; frames dropped')
            return None
        self.views[(width, height)] = view
        self.get_logger().info(f'camera frames now {width} x {height} (camera_info agrees): '
                               'table corners re-derived for it')
        return view

    # --- preflight ----------------------------------------------------------------
    def step_preflight(self):
        """Check the cell before the first arm command; raise Fatal naming what to fix."""
        from raed_ros.bridge import frames
        p = self.params
        waiting = None
        if self.arm.get_subscription_count() == 0:
            waiting = (f'no subscriber on {self.arm.topic_name}: is the controller '
                       f'{self.controller} loaded and active? (set controller / '
                       'arm_interface)')
        elif self.camera_info is None:
            waiting = ("no camera_info: remap camera_info to the camera driver's "
                       'CameraInfo topic')
        elif self.latest_image is None:
            waiting = "no camera frame: remap image to the camera driver's Image topic"
        if waiting is not None:
            if time.monotonic() > self.preflight_deadline:
                raise Fatal(f'{waiting} (waited preflight_timeout_s {p["preflight_timeout_s"]} '
                            's)')
            return
        image = self.latest_image[1]
        try:
            image.rgb()
        except frames.UnsupportedEncoding as error:
            raise Fatal(f'camera encoding {image.encoding!r} is not supported ({error}): set '
                        'the camera driver to one of ' + ', '.join(frames.ENCODINGS)
                        + (' (image_transport compressed: jpeg or png)' if image.compressed
                           else '')) from None
        except ValueError as error:
            raise Fatal(f'camera frame: {error}') from None
        info = self.camera_info
        if (info.width, info.height) != (image.width, image.height):
            raise Fatal(f'camera frames are {image.width} x {image.height} but camera_info says '
                        f'{info.width} x {info.height}: image and camera_info from one camera?')
        try:
            view = self.derive_view(image.width, image.height)
        except ValueError as error:
            raise Fatal(str(error)) from None
        self.views[(image.width, image.height)] = view
        if p['controller_mapping'] == 'paper':
            narrow = [n for n, lo, hi in zip(self.limits.joint_names, self.limits.lower,
                                             self.limits.upper)
                      if lo > -math.pi + 1e-9 or hi < math.pi - 1e-9]
            if narrow:
                raise Fatal(f'controller_mapping paper sends targets in [-pi, pi], beyond the '
                            f'limits of {", ".join(narrow)} (joint_lower / joint_upper): most '
                            'controllers would be refused; set controller_mapping: '
                            'joint_limits')
        self.preflight_done = True
        self.get_logger().info(
            f'preflight passed: {self.arm.topic_name} has a subscriber; camera '
            f'{image.width} x {image.height} {image.encoding}, table corners inside the frame')
        self.publish_state('idle', 'preflight passed')

    def check_scene(self, episode):
        """After the first reset: every object of interest in view, or raise Fatal."""
        image = self.latest_image[1]
        try:
            rgb = image.rgb()
        except ValueError as error:
            raise Fatal(f'preflight: the camera frame after the first reset: {error}') from None
        view = self.views.get((image.width, image.height)) or self.derive_view(image.width,
                                                                               image.height)
        unseen = [i for i, c in enumerate(view.centroids(view.top_view(rgb))) if math.isnan(c[0])]
        if unseen:
            grey = bool((rgb.max(axis=2) - rgb.min(axis=2)).max() == 0)
            hint = (' The camera sends grey frames (mono): the boxes need saturation from 0 '
                    'and brightness ranges that tell the objects apart.' if grey else
                    ' Check the colours in a saved frame (raed operator saves one).')
            raise Fatal(f'preflight: object(s) of interest {unseen} not seen on the table after '
                        f'the reset of episode {episode.id} (interest_hsv '
                        f'{list(self.params["interest_hsv"]) or "default"}).{hint}')
        self.scene_checked = True

    # --- the episode --------------------------------------------------------------
    def now_s(self):
        """
        Return the ROS clock (sim time with use_sim_time) in seconds.

        A joint_states stamp up to ``MAX_CLOCK_LEAD_S`` ahead stands for it:
        under load our /clock can lag behind the cell's, and a trajectory
        stamped in the cell's past would start late. Stamps further ahead are
        another clock, and never outlive it.
        """
        clock = self.get_clock().now().nanoseconds * 1e-9
        stamp = self.joint_stamp_s
        if stamp is not None and 0.0 < stamp - clock <= MAX_CLOCK_LEAD_S:
            return stamp
        return clock

    def check_clock(self):
        """Notice the ROS clock jumping back (a restarted cell): fail the episode in progress."""
        clock = self.get_clock().now().nanoseconds * 1e-9
        previous, self.clock_s = self.clock_s, clock
        if previous is None or clock >= previous - CLOCK_JUMP_S:
            return
        self.joint_stamp_s = None
        self.get_logger().warning(f'the ROS clock jumped back from {previous:.3f} s to '
                                  f'{clock:.3f} s (the cell restarted?): episodes go on on the '
                                  'new clock')
        episode = self.current
        if episode is not None and episode.phase == 'act':
            self.fail(episode, f'clock: the ROS clock jumped back by {previous - clock:.1f} s '
                      'during the episode')

    def step(self):
        """Advance the episode in progress, or start the next one."""
        self.check_clock()
        if not self.preflight_done:
            if self.queue:
                self.step_preflight()
            self.keep_state()
            return
        if self.current is None:
            self.start_next()
        episode = self.current
        if episode is not None:
            if episode.phase == 'reset':
                self.step_reset(episode)
            elif episode.phase == 'joints':
                self.step_joints(episode)
            elif episode.phase == 'act':
                self.step_act(episode)
        self.keep_state()
        self.logs.flush()

    def start_next(self):
        """Take the next queued episode; refuse at once what the arm cannot follow."""
        while self.queue and self.current is None:
            episode_id, controller = self.queue.popitem(last=False)
            try:
                points = self._plan(self.run.scenario, controller, self.limits, self.run.cell,
                                    None, self.params['controller_mapping'])
            except ValueError as error:
                # The controller alone decides it: no reset, and never re-sent.
                self.fail_id(episode_id, f'refused: {error}', retry=False)
                continue
            self.current = Episode(episode_id, controller, points)
            self.start_reset(self.current)

    def start_reset(self, episode):
        """Begin the reset the ``reset`` parameter asks for."""
        mode = self.params['reset']
        episode.deadline = time.monotonic() + self.params[
            'operator_timeout_s' if mode == 'operator' else 'reset_timeout_s']
        if mode == 'operator':
            what = ('reset the scene (objects to their start, arm home), then publish '
                    'std_msgs/Empty on scene_ready (raed operator: press Enter)')
            if not self.scene_ready:
                self.get_logger().info(f'episode {episode.id}: {what}')
            self.publish_state('waiting_for_reset', f'episode {episode.id}: waiting for the '
                               'operator', episode=episode.id, action=what)

    def reset_done(self, episode):
        """Go on after a reset: wait for a joint_states from after it, then act."""
        episode.phase = 'joints'
        episode.reset_done = time.monotonic()
        episode.reset_clock = self.now_s()
        episode.deadline = episode.reset_done + self.params['arm_timeout_s']
        self.publish_state('running', f'episode {episode.id}: running', episode=episode.id)
        self.step_joints(episode)

    def step_joints(self, episode):
        """
        Act once the arm's pose (and, the first time, a frame) after the reset is in.

        The pose must be received after the reset and stamped after it (our
        clock then; an unstamped driver's 0 is taken as it comes): a
        joint_states published before a fast reset can arrive after its
        answer, and a stream of position commands starting from that old pose
        would first drive the arm back to where the last episode left it.
        """
        frame_in = self.scene_checked or (self.latest_image is not None
                                          and self.latest_image[0] > episode.reset_done)
        received = self.joint_wall is not None and self.joint_wall > episode.reset_done
        stamped_after = received and (not self.joint_stamp_s
                                      or self.joint_stamp_s >= episode.reset_clock)
        if stamped_after and frame_in:
            if not self.scene_checked:
                self.check_scene(episode)
            self.start_act(episode)
        elif time.monotonic() > episode.deadline:
            if not frame_in:
                what = 'camera frame'
            elif received:
                what = (f'joint_states stamped after it (the latest is stamped '
                        f'{self.joint_stamp_s:.3f} s, our clock at the reset read '
                        f"{episode.reset_clock:.3f} s: is the arm's clock behind ours?)")
            else:
                what = 'joint_states'
            self.fail(episode, f'arm timeout: no {what} within '
                      f'{self.params["arm_timeout_s"]} s after the reset')

    def step_reset(self, episode):
        """Wait for the reset; go on once it is done."""
        mode = self.params['reset']
        if mode == 'none' or (mode == 'operator' and self.scene_ready):
            self.scene_ready = False
            self.reset_done(episode)
            return
        if mode == 'service':
            if episode.future is None and self.reset_client.service_is_ready():
                episode.future = self.reset_client.call_async(Trigger.Request())
            if episode.future is not None and episode.future.done():
                response = episode.future.result()
                if response is None or not response.success:
                    why = 'no response' if response is None else response.message
                    self.fail(episode, f'reset: {self.params["reset_service"]} failed ({why})')
                else:
                    self.reset_done(episode)
                return
        if time.monotonic() > episode.deadline:
            what = (f'service {self.params["reset_service"]} did not answer'
                    if mode == 'service' else 'no scene_ready from the operator')
            self.fail(episode, f'reset timeout: {what} in time')

    def start_act(self, episode):
        """Check the targets from the arm's pose, send them, open the camera window."""
        from raed_ros.bridge.commands import PositionStream
        from raed_ros.bridge.window import EpisodeWindow
        p = self.params
        try:
            points = self._plan(self.run.scenario, episode.controller, self.limits,
                                self.run.cell, self.joint_positions, p['controller_mapping'])
        except ValueError as error:
            # From the home pose it was fine: the arm is elsewhere after the reset.
            self.fail(episode, f"refused from the arm's pose after the reset: {error}")
            return
        duration = self.run.cell.steps * self.run.cell.dt
        stamped = p['arm_interface'] == 'joint_trajectory' and p['trajectory_start'] == 'stamped'
        episode.start_s = self.now_s() + (p['start_lead_s'] if stamped else 0.0)
        episode.start_wall = time.monotonic()
        episode.points = points
        episode.phase = 'act'
        episode.start_angles = self.joint_positions
        start = self.joint_positions or [0.0] * len(points[0][1])
        needed = max(abs(a - b) for _, angles in points for a, b in zip(angles, start))
        episode.moved = needed < 2 * p['motion_tolerance']   # nothing to move
        episode.deadline = time.monotonic() + p['arm_timeout_s']
        episode.last_frame = time.monotonic()
        episode.window = EpisodeWindow(
            self.view, self.run.scenario == 'air_hockey', episode.start_s,
            episode.start_s + duration, p['ground_truth'] == 'camera',
            self.run.cell.trajectory_samples, p['moved_threshold'])
        if p['arm_interface'] == 'joint_trajectory':
            self.arm.publish(self._trajectory(episode, stamped))
        else:
            episode.stream = PositionStream(points, start, p['command_rate_hz'],
                                            p['max_joint_speed'])
            self.stream_step(episode)

    def _trajectory(self, episode, stamped):
        from raed_ros.bridge.commands import trajectory_points
        msg = JointTrajectory()
        if stamped:
            nanoseconds = int(round(episode.start_s * 1e9))
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(nanoseconds, 1_000_000_000)
        msg.joint_names = list(self.joints.names)
        for time_s, positions in trajectory_points(episode.points, self.joints):
            point = JointTrajectoryPoint(positions=positions)
            point.time_from_start = Duration(nanoseconds=int(round(time_s * 1e9))).to_msg()
            msg.points.append(point)
        return msg

    def stream_step(self, episode):
        """Send the forward-position step that is due, if one is."""
        angles = episode.stream.due(self.now_s() - episode.start_s)
        if angles is not None:
            self.arm.publish(Float64MultiArray(data=self.joints.full(angles)))

    def step_act(self, episode):
        """Stream due steps; fail the episode on an arm or camera timeout."""
        now_wall = time.monotonic()
        if episode.stream is not None:
            self.stream_step(episode)
        if not episode.moved and now_wall > episode.deadline:
            reason = ('no joint_states from the arm' if self.joint_positions is None
                      else 'the arm did not move')
            self.fail(episode, f'arm timeout: {reason} within {self.params["arm_timeout_s"]} s')
        elif now_wall - episode.last_frame > self.params['camera_timeout_s']:
            self.fail(episode, f'camera timeout: no frame of the episode window for '
                      f'{self.params["camera_timeout_s"]} s')

    def report(self, episode):
        """Publish the episode's observation (and camera ground truth) with its stamp."""
        p = self.params
        if not episode.moved:
            self.fail(episode, 'arm timeout: the arm did not move during the episode')
            return
        truth = None
        if p['ground_truth'] == 'camera':
            truth, reason = episode.window.truth()
            if truth is None:
                self.fail(episode, f'camera ground truth: {reason}')
                return
        observation = episode.window.observation().clip(0.0, 1.0)
        self.observations.publish(convert.observation_to_image_bytes(
            observation, episode.id, p['camera_frame'], p['observation_encoding']))
        if truth is not None:
            self.truths.publish(convert.ground_truths_to_cloud_bytes([(episode.id, truth)],
                                                                     p['table_frame']))
        wall = time.monotonic() - episode.start_wall
        if wall > 0:
            self.real_time_factor = (episode.window.end_s - episode.window.start_s) / wall
        self.get_logger().debug(f'episode {episode.id}: {episode.window.frames} frames')
        self._finish(episode, succeeded=True)

    def fail(self, episode, reason):
        """Report a failed episode (aurora_node re-sends it); halt on a persistent fault."""
        self.get_logger().warning(f'episode {episode.id} failed: {reason}')
        self.fail_id(episode.id, reason, retry=True)
        self._finish(episode, succeeded=False)
        cause = reason.split(':')[0]
        count = self.streak[1] + 1 if self.streak[0] == cause else 1
        self.streak = (cause, count)
        limit = self.params['max_consecutive_failures']
        if limit and count >= limit and self.halted is None:
            self.halt(f'{count} episodes in a row failed with "{cause}", the last: {reason}')

    def fail_id(self, episode_id, reason, retry):
        """Publish an episode's failure on episode_status; ``retry`` False: a re-send is futile."""
        if not retry:
            self.logs.say(reason.split(':')[0], f'episode {episode_id} {reason} (not sent, '
                          'never re-sent)')
        msg = DiagnosticArray()
        msg.header.stamp = convert.episode_stamp(episode_id)
        msg.header.frame_id = self.params['table_frame']
        msg.status = [DiagnosticStatus(level=DiagnosticStatus.ERROR, name='episode',
                                       message=reason, hardware_id=self.get_name(),
                                       values=[KeyValue(key='episode', value=str(episode_id)),
                                               KeyValue(key='reason', value=reason),
                                               KeyValue(key='retry',
                                                        value='true' if retry else 'false')])]
        self.status.publish(msg)

    def halt(self, reason):
        """Stop commanding the arm: refuse every held and later episode, say why."""
        self.halted = reason
        self.get_logger().error(f'halted: {reason}. No more arm commands: fix the cause, then '
                                'resume the run')
        for episode_id in list(self.queue):
            self.fail_id(episode_id, f'halted: {reason}', retry=False)
        self.queue.clear()
        self.publish_state('halted', reason, action='fix the cause, then resume the run '
                           '(raed cell --resume, or aurora_node resume: true)')

    def _finish(self, episode, succeeded):
        if self.current is episode:
            self.current = None
        if succeeded:
            self.streak = (None, 0)
            self.finished += 1
            wall = time.monotonic() - (episode.reset_done or episode.start_wall)
            self.pace = wall if self.pace is None else 0.8 * self.pace + 0.2 * wall
            self.done[episode.id] = None
            while len(self.done) > REMEMBERED_EPISODES:
                self.done.popitem(last=False)
        if self.halted is None:
            self.publish_state('idle' if not self.queue else 'running',
                               f'episode {episode.id} ' + ('done' if succeeded else 'failed'))

    # --- cell_state ---------------------------------------------------------------
    def publish_state(self, state, message, episode=None, action=''):
        """Publish cell_state (latched): the state, its episode, what to do, held work, pace."""
        self.state = (state, message, episode, action)
        held = len(self.queue) + (self.current is not None)
        values = {'state': state, 'episode': '' if episode is None else str(episode),
                  'action': action, 'held': str(held), 'finished': str(self.finished),
                  'pace_s': '' if self.pace is None else f'{self.pace:.3f}',
                  'real_time_factor': ('' if self.real_time_factor is None
                                       else f'{self.real_time_factor:.3f}'),
                  'period_s': f'{self.params["state_period_s"]:g}',
                  'resends_held': str(self.resends_held)}
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        level = DiagnosticStatus.ERROR if state in ('halted', 'failed') else DiagnosticStatus.OK
        msg.status = [DiagnosticStatus(level=level, name='cell', message=message,
                                       hardware_id=self.get_name(),
                                       values=[KeyValue(key=k, value=v)
                                               for k, v in values.items()])]
        self.states.publish(msg)
        self.state_sent = time.monotonic()

    def keep_state(self):
        """Re-publish cell_state every ``state_period_s`` (held work and pace change)."""
        if self.state is not None and \
                time.monotonic() - self.state_sent >= self.params['state_period_s']:
            self.publish_state(*self.state)


def main(args=None):
    """Run the bridge until SIGINT / SIGTERM, or a preflight failure (exit status 2)."""
    stop, executor = runtime.start(args)
    node = runtime.create_or_refuse(EpisodeBridgeNode)
    executor.add_node(node)
    slice_s = min(runtime.SPIN_SLICE_S, 1.0 / node.params['command_rate_hz'])
    status = 0
    try:
        while not stop:
            executor.spin_once(timeout_sec=slice_s)
            runtime.drain([node.command_sub])
            try:
                node.step()
            except Fatal as error:
                node.get_logger().error(f'{str(error).rstrip(".")}. No arm command was '
                                        'sent; exiting')
                node.publish_state('failed', str(error), action='fix the parameter named, '
                                   'then start again')
                status = 2
                break
    finally:
        runtime.finish(node, executor)
    return status


if __name__ == '__main__':
    sys.exit(main())
