"""
The episode contract of the graph, written down once: topics, types, QoS, stamps.

Topic names are relative, so namespaces and remapping apply. The constants
below are what the nodes subscribe and publish; :data:`CONTRACT` adds, per
topic, its message type, who publishes and who takes it, its QoS profile (a name
in :mod:`raed_ros.nodes.qos`), what its ``header.stamp`` holds and what one
message is. The README's topic table is checked against it
(test/test_nodes_topics.py), and a new node (a bridge to the real cell, a
recorder) reads its topics from here. Plain data: no rclpy import.

The stamp rule (:data:`STAMP_RULE`): an episode id is a non-negative int64,
unique in a run, carried as ``header.stamp`` = that many nanoseconds since time
zero (:func:`raed_ros.nodes.convert.episode_stamp`).
"""

import dataclasses

CONTROLLER_TARGETS = 'controller_targets'   # sensor_msgs/JointState, aurora -> sim, distraction
CLEAN_TARGETS = 'clean_targets'             # sensor_msgs/JointState, aurora -> sim, no DI
DISTRACTIONS = 'distractions'               # diagnostic_msgs/DiagnosticArray, distraction -> sim
OBSERVATION = 'observation'                 # sensor_msgs/Image, sim -> aurora
GROUND_TRUTH = 'ground_truth'               # sensor_msgs/PointCloud2, sim -> aurora
APPLIED_DISTRACTION = 'ground_truth/distraction'  # diagnostic_msgs/DiagnosticArray, sim -> aurora
COLLECTION_BDS = 'collection/bds'           # sensor_msgs/PointCloud2, aurora (latched)
DIAGNOSTICS = 'diagnostics'                 # diagnostic_msgs/DiagnosticArray, aurora (latched)
EPISODE_STATUS = 'episode_status'           # diagnostic_msgs/DiagnosticArray, bridge -> aurora
WORK_REQUESTS = 'work_requests'             # diagnostic_msgs/DiagnosticArray, sim -> aurora
CELL_STATE = 'cell_state'                   # diagnostic_msgs/DiagnosticArray, bridge (latched)

STAMP_RULE = 'episode id e: header.stamp.sec = e // 10**9, header.stamp.nanosec = e % 10**9'
# What header.stamp holds, per topic:
STAMP_EPISODE = 'episode'              # the id of the one episode the message is about
STAMP_FIRST_EPISODE = 'first episode'  # several episodes, each with its id in the data
STAMP_CLOCK = 'clock'                  # the node's clock (state for viewers, no episode)

# Node roles, as the README's "from -> to" column names them.
AURORA, SIMULATOR, DISTRACTION, VIEWERS = 'aurora', 'simulator', 'distraction', 'viewers'
# episode_bridge_node: the episode contract on top of a camera and an arm (a real cell).
BRIDGE = 'bridge'


@dataclasses.dataclass(frozen=True)
class Topic:
    """One row of the contract: a topic and everything both ends must agree on."""

    name: str
    message_type: str       # the ROS message type, package/Name
    publishers: tuple       # roles that publish it
    subscribers: tuple      # roles that take it
    qos: str                # a profile of raed_ros.nodes.qos (EPISODE, SENSOR, LATCHED)
    stamp: str              # STAMP_EPISODE, STAMP_FIRST_EPISODE or STAMP_CLOCK
    message: str            # what one message is
    subscriber_qos: tuple = ()  # other profiles a subscriber may take it with

    def __post_init__(self):
        """Reject a stamp rule that is not one of the three."""
        if self.stamp not in (STAMP_EPISODE, STAMP_FIRST_EPISODE, STAMP_CLOCK):
            raise ValueError(f'topic {self.name}: unknown stamp rule {self.stamp!r}')


CONTRACT = (
    Topic(CONTROLLER_TARGETS, 'sensor_msgs/JointState', (AURORA,),
          (SIMULATOR, DISTRACTION, BRIDGE), 'EPISODE', STAMP_EPISODE,
          'the controller of one episode'),
    Topic(CLEAN_TARGETS, 'sensor_msgs/JointState', (AURORA,), (SIMULATOR,), 'EPISODE',
          STAMP_EPISODE, 'a controller to re-run without distraction (metrics)'),
    Topic(DISTRACTIONS, 'diagnostic_msgs/DiagnosticArray', (DISTRACTION,), (SIMULATOR,),
          'EPISODE', STAMP_FIRST_EPISODE,
          'the distraction verdicts (also "none") of up to 32 episodes, one value each'),
    Topic(OBSERVATION, 'sensor_msgs/Image', (SIMULATOR, BRIDGE), (AURORA,), 'EPISODE',
          STAMP_EPISODE, 'the end-of-episode 40 x 40 observation',
          # aurora_node takes results into bounded queues (RESULTS), and with
          # observation_reliability: best_effort with SENSOR.
          subscriber_qos=('RESULTS', 'SENSOR')),
    Topic(GROUND_TRUTH, 'sensor_msgs/PointCloud2', (SIMULATOR, BRIDGE), (AURORA,), 'EPISODE',
          STAMP_FIRST_EPISODE,
          'final object positions, moved flags, puck trajectory of the episodes of one chunk',
          subscriber_qos=('RESULTS',)),
    Topic(APPLIED_DISTRACTION, 'diagnostic_msgs/DiagnosticArray', (SIMULATOR,), (AURORA,),
          'EPISODE', STAMP_FIRST_EPISODE,
          'the distractions the episodes of one chunk actually ran with, one value each',
          subscriber_qos=('RESULTS',)),
    Topic(WORK_REQUESTS, 'diagnostic_msgs/DiagnosticArray', (SIMULATOR,), (AURORA,), 'EPISODE',
          STAMP_CLOCK,
          "a simulator's name, commands taken so far and free capacity "
          "(a heartbeat; commands then carry their simulator's name as frame_id)",
          subscriber_qos=('RESULTS',)),
    Topic(COLLECTION_BDS, 'sensor_msgs/PointCloud2', (AURORA,), (VIEWERS,), 'LATCHED',
          STAMP_CLOCK, 'the whole collection in BD space, after each iteration'),
    Topic(DIAGNOSTICS, 'diagnostic_msgs/DiagnosticArray', (AURORA,), (VIEWERS,), 'LATCHED',
          STAMP_CLOCK, 'iteration, collection size, L, metrics'),
    Topic(EPISODE_STATUS, 'diagnostic_msgs/DiagnosticArray', (BRIDGE,), (AURORA,), 'EPISODE',
          STAMP_EPISODE, 'a failed episode: its id (value `episode`), the reason, and '
          '`retry` false when a re-send cannot change it', subscriber_qos=('RESULTS',)),
    Topic(CELL_STATE, 'diagnostic_msgs/DiagnosticArray', (BRIDGE,), (AURORA, VIEWERS),
          'LATCHED', STAMP_CLOCK,
          "the real cell's state (`state`: preflight, idle, waiting_for_reset, running, "
          'halted, failed), its episode, what the operator should do, episodes held, pace'),
)
BY_NAME = {topic.name: topic for topic in CONTRACT}


def topic(name):
    """Return the :class:`Topic` of ``name`` (KeyError naming it when there is none)."""
    try:
        return BY_NAME[name]
    except KeyError:
        raise KeyError(f'no topic {name!r} in the contract; known: {sorted(BY_NAME)}') from None
