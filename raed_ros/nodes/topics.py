"""
Topic names of the graph, all relative so namespaces and remapping apply.

Episode topics carry one message per episode, stamped with the episode id
(:func:`raed_ros.nodes.convert.episode_stamp`).
"""

CONTROLLER_TARGETS = 'controller_targets'   # sensor_msgs/JointState, aurora -> sim, distraction
CLEAN_TARGETS = 'clean_targets'             # sensor_msgs/JointState, aurora -> sim, no DI
DISTRACTIONS = 'distractions'               # diagnostic_msgs/DiagnosticArray, distraction -> sim
OBSERVATION = 'observation'                 # sensor_msgs/Image, sim -> aurora
GROUND_TRUTH = 'ground_truth'               # sensor_msgs/PointCloud2, sim -> aurora
APPLIED_DISTRACTION = 'ground_truth/distraction'  # diagnostic_msgs/DiagnosticArray, sim -> aurora
COLLECTION_BDS = 'collection/bds'           # sensor_msgs/PointCloud2, aurora (latched)
DIAGNOSTICS = 'diagnostics'                 # diagnostic_msgs/DiagnosticArray, aurora (latched)
