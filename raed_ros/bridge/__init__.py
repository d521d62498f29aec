"""
The episode bridge's core: a camera stream and an arm turned into episodes.

Plain Python, numpy and OpenCV (no rclpy), wrapped by
``raed_ros.nodes.episode_bridge_node``:

* :mod:`raed_ros.bridge.frames`: camera pixels of any supported encoding, or
  image_transport's compressed frames, -> RGB (and back, for stand-in cameras);
* :mod:`raed_ros.bridge.table`: the table homography (four corners), colour
  segmentation and the 40 x 40 observation of one frame;
* :mod:`raed_ros.bridge.window`: an episode's frames -> the paper's observation
  (snapshot or long exposure) and ground truth from the camera;
* :mod:`raed_ros.bridge.arm`: a controller -> checked joint targets at the
  stage times, in ros2_control conventions;
* :mod:`raed_ros.bridge.commands`: those targets as the arm's controller
  accepts them (every configured joint, streamed forward-position steps).
"""
