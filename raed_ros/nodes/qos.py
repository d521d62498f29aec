"""
QoS profiles of the graph's topics, chosen once so every node agrees.

A burst of 256 commands on a depth-10 queue loses most of it in these wheels,
so episode traffic (commands, distractions, observations, ground truth) is
published reliable with KEEP_ALL history (EPISODE): nothing an AURORA batch
sends is dropped. A reliable publisher also matches best-effort subscribers, so
RViz / Foxglove with sensor-data QoS can watch the observations. The reverse
does not hold: a best-effort publisher (a real camera driver) only matches a
best-effort subscriber, hence aurora_node's ``observation_reliability``
parameter.

What a subscriber keeps is another matter. A KEEP_ALL reader holds every
message it has not taken, whoever sent it and however large: Fast DDS bounds it
by count only (5,000 samples by default), never by bytes, and aurora_node takes
nothing while it trains, so a flood of 1000 x 1000 float images (4 MB each)
grew it by gigabytes. aurora_node therefore subscribes to the episode topics it
takes (observation, ground_truth, ground_truth/distraction, episode_status,
work_requests) with RESULTS: reliable, KEEP_LAST ``RESULTS_DEPTH`` = 512, twice
Table 1's batch (:func:`inbound` doubles a larger run's batch): a burst of two
whole batches is never lost, and nothing beyond that is kept. History is no
part of QoS compatibility: a reliable KEEP_LAST subscriber matches the reliable
KEEP_ALL publishers. ``cell_state`` is LATCHED (depth 1) on both sides.

A depth bounds messages, not bytes: the worst case is the depth times the
largest message a sender makes. aurora_node keeps far below it by taking its
queues also while it trains or records (:mod:`raed_ros.nodes.busy_drain`) and by
refusing oversized messages from their header fields (:mod:`raed_ros.nodes.convert`):
measured on 2 cores, six topics flooded with 3-14 MB messages at 60 MB/s
left it 150-190 MB above an undisturbed run, however long the flood. A sender
faster than it can take (~5x that here) fills the queues to their depth.

Fast DDS's history memory policy (rmw_fastrtps sets PREALLOCATED_WITH_REALLOC
for every reader, unless RMW_FASTRTPS_USE_QOS_FROM_XML) keeps each queue slot
at the largest sample it held: measured with one reader, a 512-deep queue
filled once with 4 MB images stayed at 2.1 GB after it was taken, where
DYNAMIC went back to 135 MB. Under the paced flood above aurora_node's peak
was no lower with DYNAMIC (its queues never fill), and choosing it means
RMW_FASTRTPS_USE_QOS_FROM_XML for the whole graph (the profile file then sets
publication mode and data sharing too), so it is left as rmw sets it.
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

# Episode traffic: lossless bursts of any batch size.
EPISODE = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)

# Observations from a best-effort camera: sensor-data QoS, deep enough for a batch
# (paper.BATCH_SIZE_CONTROLLERS = 256 episodes per iteration, Table 1).
SENSOR = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1024,
                    reliability=ReliabilityPolicy.BEST_EFFORT,
                    durability=DurabilityPolicy.VOLATILE)

# Live state (collection BDs, metrics): the latest value, also for late joiners.
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)

# What aurora_node takes from EPISODE topics: as reliable, but a bounded queue
# of twice Table 1's batch (paper.BATCH_SIZE_CONTROLLERS = 256).
RESULTS_DEPTH = 512
RESULTS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=RESULTS_DEPTH,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)

RELIABILITY = {'reliable': RESULTS, 'best_effort': SENSOR}
# The profiles by the names raed_ros.contract.topics.CONTRACT and the docs use.
PROFILES = {'EPISODE': EPISODE, 'SENSOR': SENSOR, 'LATCHED': LATCHED, 'RESULTS': RESULTS}


def profile(name):
    """Return the profile called ``name`` in the topic contract (``EPISODE`` ...)."""
    try:
        return PROFILES[name]
    except KeyError:
        raise ValueError(f'QoS profile: expected one of {sorted(PROFILES)}, '
                         f'got {name!r}') from None


def inbound(published, batch_size=0):
    """
    Return the profile to subscribe with to a topic published with ``published``.

    EPISODE (KEEP_ALL) becomes RESULTS: reliable, KEEP_LAST, at least twice
    ``batch_size`` deep; any other profile is its own subscriber profile.
    """
    if published is not EPISODE and published is not RESULTS:
        return published
    if 2 * batch_size <= RESULTS_DEPTH:
        return RESULTS
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2 * batch_size,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def observation_qos(reliability, batch_size=0):
    """Return the observation subscription profile for ``reliable`` / ``best_effort``."""
    try:
        chosen = RELIABILITY[reliability]
    except KeyError:
        raise ValueError(f'observation_reliability: expected one of {sorted(RELIABILITY)}, '
                         f'got {reliability!r}') from None
    return inbound(chosen, batch_size)
