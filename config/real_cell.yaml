# Template for a real cell: a camera driver (image, camera_info) and a ros2_control arm
# (joint_trajectory_controller or forward_position_controller, joint_states).
# Copy it, then set the corners (raed calibrate --image frame.png), colours and limits.
# README "Real cell" gives the commands.
/**:
  ros__parameters:
    scenario: object_arrangement
    method: raed
    stochasticity: 0.0        # a real cell's distractions are its own; this draws none
    seed: 0
    aurora:
      iterations: 20
      batch_size: 32          # ~32 x (10 s + reset) per iteration on the arm
      figures: false

aurora_node:
  ros__parameters:
    out_dir: runs/real
    expected_command_subscribers: 1   # episode_bridge_node
    ground_truth: false               # true with episode_bridge_node's ground_truth: camera
    clean_metrics: false              # no distraction-free re-runs on a real cell
    episode_time_s: 40.0              # 10 s episode + reset by hand; the first batch timeout
                                      # (then the bridge's cell_state paces the batch)
    progress_every_s: 60.0

episode_bridge_node:
  ros__parameters:
    reset: operator           # a person resets; std_msgs/Empty on scene_ready when done
    operator_timeout_s: 300.0
    arm_interface: joint_trajectory
    controller: joint_trajectory_controller   # topic <controller>/joint_trajectory
    joint_names: [joint_1, joint_2, joint_3, joint_4]   # the arm's joints AURORA drives
    joint_lower: [-3.14, -2.0, -2.0, -2.0]
    joint_upper: [3.14, 2.0, 2.0, 2.0]
    controller_mapping: joint_limits   # a controller value c -> lower + c (upper - lower)
    # An arm of more joints: every joint the controller has, in its order, and where
    # the ones AURORA does not drive stay (one position each, in that order).
    controller_joints: []     # e.g. [joint_1, joint_2, joint_3, joint_4, joint_5, joint_6]
    held_positions: []        # e.g. [0.0, 1.57]
    max_joint_speed: 1.5      # rad/s over a stage; forward_position steps never exceed it
    command_rate_hz: 50.0     # forward_position: commands per second along each stage
    max_consecutive_failures: 3   # the same failure this often in a row halts the cell
    arm_timeout_s: 5.0
    camera_timeout_s: 5.0
    table_corners_px: [0, 0, 0, 0, 0, 0, 0, 0]   # SET ME: raed calibrate --image frame.png
    corners_image_size: [640, 480]
    # HSV boxes (H 0-179, S/V 0-255), 6 numbers each: every object (distractors too) ...
    object_hsv: [5, 120, 80, 25, 255, 255, 45, 120, 80, 75, 255, 255]
    # ... and one per object of interest, in index order (ground_truth: camera).
    interest_hsv: [5, 120, 80, 25, 255, 255, 45, 120, 80, 75, 255, 255]
    ground_truth: none        # or camera
