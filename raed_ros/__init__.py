"""
raed_ros: distraction-robust behaviour representations in a simulated robot cell.

The core (``raed_ros.cell``, ``raed_ros.models``, ``raed_ros.aurora``) is plain
Python with no ROS import; ``raed_ros.nodes`` holds the thin ROS 2 adapters.
"""

__version__ = '0.1.0'
