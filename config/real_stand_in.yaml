# The real-cell graph on the live stand-in cell (README "Real cell"):
#   raed cell --real-stand-in --config config/real_stand_in.yaml --real-time-factor 10
# live_cell_node (clock, camera, arm, reset_scene) + episode_bridge_node + aurora_node,
# every node with use_sim_time. A small budget: on a real cell one episode takes
# 10 s plus the reset, so a batch of 256 takes about an hour; here 3 iterations of 32.
/**:
  ros__parameters:
    scenario: air_hockey
    method: raed
    stochasticity: 0.5        # the live cell draws its own distractions with it
    seed: 0
    aurora:
      iterations: 3
      batch_size: 32
      first_training_iteration: 2
      training_frequency: 2
      metrics_every: 1
      figures: false
    training:
      max_epochs: 3
      max_train_samples: 512

live_cell_node:
  ros__parameters:
    image_width: 640
    image_height: 480
    fps: 30.0
    camera_position: [2.5, -2.6, 7.0]   # table units, the table spans [0, 5] x [0, 5]
    camera_look_at: [2.5, 2.4, 0.0]
    camera_fov_deg: 60.0
    camera_encoding: rgb8     # as a lab's camera: bgr8, mono8, yuv422, yuyv, bayer_rggb8, ...
    camera_compressed: ''     # jpeg | png: also image/compressed (image_transport's format)
    joint_names: [joint_1, joint_2, joint_3, joint_4]

episode_bridge_node:
  ros__parameters:
    reset: service            # service | operator | none
    reset_service: reset_scene
    arm_interface: joint_trajectory   # or forward_position
    joint_names: [joint_1, joint_2, joint_3, joint_4]
    joint_lower: [-3.141592653589793, -3.141592653589793, -3.141592653589793, -3.141592653589793]
    joint_upper: [3.141592653589793, 3.141592653589793, 3.141592653589793, 3.141592653589793]
    max_joint_speed: 2.0      # rad/s over a stage; the paper's controllers need <= 1.26
    # From `raed calibrate --stand-in` (0.41 px from the camera's true corners).
    table_corners_px: [127.39, 390.28, 512.61, 390.28, 457.28, 123.64, 182.72, 123.64]
    corners_image_size: [640, 480]
    # HSV boxes (OpenCV scale: H 0-179, S/V 0-255), 6 numbers each: every object,
    # the random puck included (orange, green, red at both ends of the hue circle) ...
    object_hsv: [5, 120, 80, 25, 255, 255, 45, 120, 80, 75, 255, 255,
                 0, 120, 80, 4, 255, 255, 170, 120, 80, 179, 255, 255]
    # ... and one box per object of interest, for ground truth from the camera (orange puck).
    interest_hsv: [5, 120, 80, 25, 255, 255]
    ground_truth: camera
    moved_threshold: 0.02
