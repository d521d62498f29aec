"""
Recording, reading and analysing the graph's traffic as rosbag2 bags, without ROS.

Everything here is plain Python on the ``rosbags`` library (no rclpy): a bag
written by ``recorder_node`` or ``raed run --record`` can be read, analysed
(``raed analyze``) and re-learned (``--retrain``) on a machine with no ROS.
:mod:`graph` names the recorded topics, :mod:`writer` writes a bag that
survives SIGKILL, :mod:`reader` reads one back (also one without its
metadata / summary), :mod:`messages` decodes the episode messages,
:mod:`analysis` rebuilds the run and its metrics.
"""
