"""
What each node parameter means: the descriptions ``ros2 param describe`` shows.

One table for every parameter the nodes declare. :data:`RUN_CONFIG` covers the
run config (:class:`raed_ros.run_config.RunConfig`, flat names: the top level and
the ``cell.*``, ``training.*`` and ``aurora.*`` fields; the dataclasses give the
defaults and the reasons behind them), :data:`NODES` each node's own parameters
(its ``NODE_PARAMETERS`` give the defaults). The ``runtime`` declaration helpers
put these into each parameter's ``ParameterDescriptor``; a parameter added
without a line here is declared with an empty description, and
test/test_nodes_parameter_descriptions.py fails until it gets one. Plain data: no
rclpy, so the tests and docs can read it anywhere.
"""

RUN_CONFIG = {
    # The top level (raed_ros.run_config).
    'scenario': "the cell's task: object_arrangement | air_hockey",
    'method': 'the learner of the behavioural descriptors: a name in '
              "raed_ros.models.registry.LEARNERS (the paper's: ae, raed, raed-kl, raed-lin)",
    'stochasticity': 'environment stochasticity p in [0, 1]: the chance that an episode '
                     'gets a distraction',
    'seed': "the run's seed: variation, network initialisation and every distraction draw",
    'distraction_kind': "a name in raed_ros.cell.kinds.KINDS; empty: the scenario's default "
                        'kind',
    # cell.* (raed_ros.cell.CellConfig; docs/CELL.md gives the reasons).
    'cell.hz': 'physics steps per simulated second',
    'cell.servo_gain': 'joint servo: motor speed = gain x angle error (rad/s per rad)',
    'cell.solver_iterations': 'constraint / contact solver iterations per step',
    'cell.collision_slop': 'allowed contact overlap (table units)',
    'cell.trajectory_samples': "samples of the non-random puck's trajectory, equally "
                               'spaced in time',
    'cell.moved_threshold': 'an object of interest moved when its largest displacement '
                            'exceeds this (table units)',
    'cell.arm_self_collision': "whether the arm's links collide with each other",
    'cell.native_stepping': 'step with the compiled loop when a C compiler is available '
                            '(bit-identical outcome, faster)',
    'cell.duration_s': 'simulated seconds per episode (Table 5)',
    # training.* (raed_ros.models.TrainingConfig; Table 4 unless noted).
    'training.batch_size': 'samples per gradient step (Table 4)',
    'training.learning_rate': 'Adam learning rate (Table 4)',
    'training.adam_betas': 'Adam betas [beta1, beta2] (Table 4)',
    'training.max_epochs': 'most epochs per fit (Table 4)',
    'training.early_stopping': "stop a fit by Table 4's early-stopping rule",
    'training.early_stopping_window': 'epochs over which early stopping judges the '
                                      'validation loss (Table 4)',
    'training.validation_fraction': 'share of the samples held out for validation',
    'training.penalty_weight': 'weight of the penalty of RAED-KL / RAED-LIN (loss = C + '
                               'weight x P)',
    'training.warm_start': 'continue each fit from the previous weights and Adam state',
    'training.max_train_samples': 'cap on the samples of one fit (a random subset); null: '
                                  'all',
    'training.init_output_bias': 'before the first fit, set the output bias to the logit of '
                                 'the mean pixel (beyond the paper)',
    'training.device': 'auto (CUDA when available, else CPU) | cpu | cuda',
    'training.fast_path': 'channels-last convolutions and, where the hardware has it, '
                          'bfloat16 autocast',
    'training.fast_dtype': "the fast path's dtype: auto | bfloat16 | float32",
    'training.micro_batch': 'samples per forward / backward part of a batch (its gradient '
                            "is summed over them); null: the fast path's choice",
    'training.inference_chunk': 'encode / predict in chunks of this many samples',
    'training.threads': "torch CPU threads while fitting and encoding; null: torch's "
                        'setting',
    'training.kl_bd': "RAED-KL's BD: sample (drawn from N(mean, variance), as the paper) | "
                      'mean',
    # aurora.* (raed_ros.aurora.AuroraConfig; Table 1 unless noted, docs/AURORA.md).
    'aurora.iterations': "iteration budget; null: the scenario's (Table 1)",
    'aurora.batch_size': 'new controllers per iteration (Table 1)',
    'aurora.target_size': 'collection target size (Table 1)',
    'aurora.first_training_iteration': 'iteration of the first training (Table 1)',
    'aurora.training_frequency': 'iterations between trainings (Table 1)',
    'aurora.mutation_rate': 'chance that polynomial mutation changes a gene (Table 1)',
    'aurora.crossover_rate': 'chance that a parent pair is crossed by SBX (Table 1)',
    'aurora.eta_mutation': "polynomial mutation's distribution index eta_m (Table 1)",
    'aurora.eta_crossover': "SBX's distribution index eta_c (Table 1)",
    'aurora.l_init_factor': 'initial novelty threshold L = factor x (V / N_target)^(1/d)',
    'aurora.l_alpha': 'L control: per iteration L *= 1 + alpha (N - N_target)',
    'aurora.l_rebuild_eps': 'the rebuild after a training re-adds members at L (1 - eps)',
    'aurora.l_rescale_on_training': 'after a training, scale L by how much the BD cloud '
                                    'grew or shrank (beyond the paper)',
    'aurora.l_keep_size_on_training': 'after a training, set L so the rebuild keeps '
                                      'min(N, N_target) members (beyond the paper)',
    'aurora.container_update_period': 'also rebuild an oversized collection every this '
                                      'many iterations; 0: only at trainings',
    'aurora.oracle_no_move_bd': 'A DIAGNOSTIC, not a method: members whose episode moved no '
                                'object of interest (ground truth) share one BD, as the '
                                "AE's identical images do",
    'aurora.checkpoint_every': 'write a checkpoint every this many iterations',
    'aurora.metrics_every': 'compute the metrics (a distraction-free re-evaluation) every '
                            'this many iterations',
    'aurora.figures': "write the run's figures (figures/*.png)",
}

RUN_ID = ('the run served, <seed>-<hex tag> (raed cell sets it); empty: the run of the first '
          'tagged command taken')
CAMERA_FRAME = 'frame_id of the observation images'
TABLE_FRAME = 'frame_id of the ground truth (table coordinates)'
OBSERVATION_ENCODING = 'encoding of the observation images: 32FC1 | mono8 (8-bit, lossy)'
JOINT_NAMES = "the arm's joints driven by controller joints 1-4"

SIMULATOR_NODE = {
    'camera_frame': CAMERA_FRAME,
    'table_frame': TABLE_FRAME,
    'observation_encoding': OBSERVATION_ENCODING,
    'workers': 'Simulator worker processes; 0: one per core',
    'worker_stall_s': 'a chunk running longer than this restarts the workers (it runs '
                      'again); 0: max(10 s, 5 x the median chunk time), 120 s at first',
    'chunk_size': 'ready episodes (target and verdict in) run in chunks of this many; each '
                  "chunk's results are published when it finishes",
    'distraction_wait_s': 'look this long for a distraction node before taking commands',
    'distraction_timeout_s': 'an episode without its verdict after this long is logged (and '
                             'keeps waiting)',
    'run_id': RUN_ID,
}

DISTRACTION_NODE = {
    'table_frame': 'frame_id of the verdicts',
    'run_id': RUN_ID,
}

AURORA_NODE = {
    'out_dir': 'run directory (the files of raed run)',
    'resume': 'continue from out_dir/checkpoint.pt',
    'expected_command_subscribers': 'wait for this many controller_targets subscribers '
                                    'before the first batch (the simulators, plus one for '
                                    'the distraction node)',
    'graph_wait_s': 'exit 1 if the graph is not up by then',
    'result_timeout_s': 're-send episodes without results after this long',
    'max_resends': 're-sends per episode; then AURORA is told without it (recorded as '
                   'rejected)',
    'observation_reliability': 'reliable | best_effort (for a best-effort observation '
                               'publisher)',
    'bd_frame': 'frame_id of the collection/bds point cloud',
    'ground_truth': 'false: the cell publishes no ground_truth; the metrics are left empty',
    'clean_metrics': 'false: no clean_targets / ground_truth/distraction; the '
                     'distraction-free metrics are left empty',
    'episode_time_s': 'seconds per episode on the cell, reset included; > 0: a batch waits '
                      'max(result_timeout_s, 2 x batch x this)',
    'progress_every_s': 'a log line with episodes done / batch and an ETA this often while '
                        'a batch is out',
    'lost_floor_s': 'a simulator that pulls work and is silent for lost_factor x its median '
                    'chunk time, and at least this, is lost; its episodes go to the others',
    'lost_factor': 'see lost_floor_s',
    'max_misses': 'a simulator that holds episodes past its deadline this many times in a row, '
                  'finishing none, is dropped for the run; its episodes go to the others',
    'no_simulator_timeout_s': 'with every simulator dropped, the run stops (exit status 5, '
                              'checkpoint kept) when none new comes within this',
    'run_id': "this run's id, <seed>-<hex tag> (raed cell gives every node of its graph the "
              'same one); empty: a fresh one',
    'check_distractions': "check every applied distraction against this run's own draw; a "
                          'result that disagrees is dropped, and past 16 the run stops',
}

RECORDER_NODE = {
    'out_dir': 'the bag goes to out_dir/bag (bag.1, ... when one exists)',
    'bag_path': 'record exactly here instead (empty: under out_dir)',
    'storage': 'bag storage: mcap | sqlite3',
    'compression': 'zstd | lz4 (MCAP chunks; sqlite3: zstd message by message, lz4 '
                   'refused) | none',
    'topics': "the topics to record (relative names); default: the graph's topics",
    'camera_topic': "also record a real cell's camera stream (sensor_msgs/Image, sensor "
                    'QoS); empty: none',
    'camera_every': 'of the camera frames (inside the episode windows with camera_window), '
                    'record every k-th',
    'camera_window': 'record only camera frames received while an episode is open: after '
                     'its controller_targets command, before its observation',
    'flush_s': 'flush the bag this often (seconds)',
    'match_wait_s': 'wait this long for publishers on the other topics before subscribing '
                    'to controller_targets',
    'run_id': 'the run recorded (<seed>-<hex tag>, set by raed cell): the analysis takes '
              "that run's messages only",
}

EPISODE_BRIDGE_NODE = {
    'reset': 'how a scene is reset before an episode: service | operator | none',
    'reset_service': 'the std_srvs/Trigger service that resets the scene (reset: service)',
    'reset_timeout_s': "the reset service call, or the operator's scene_ready, must come "
                       'within this',
    'operator_timeout_s': 'how long an operator gets to reset the scene (reset: operator)',
    'arm_interface': 'joint_trajectory | forward_position',
    'controller': "the arm's ros2_control controller; empty: the interface's default",
    'joint_names': JOINT_NAMES,
    'joint_lower': 'lower joint limits (rad); controller_mapping joint_limits maps a '
                   'controller value of 0 here, paper refuses targets below',
    'joint_upper': 'upper joint limits (rad); controller_mapping joint_limits maps a '
                   'controller value of 1 here, paper refuses targets above',
    'controller_mapping': 'joint_limits (the real-cell mapping: c in [0, 1] onto each '
                          "joint's [lower, upper]) | paper (pi (2 c - 1), the simulator's)",
    'controller_joints': "every joint of the arm's controller, in its order; empty: "
                         'joint_names',
    'held_positions': 'positions (rad) of the controller joints not in joint_names, in '
                      'controller order',
    'max_joint_speed': 'targets faster than this (rad/s, averaged over a stage) are refused; '
                       'forward_position steps never exceed it',
    'command_rate_hz': 'forward_position: commands streamed per second along each stage',
    'trajectory_start': 'receipt (header stamp 0: the controller starts on receipt) | '
                        'stamped (now + start_lead_s)',
    'arm_timeout_s': 'the arm must start moving within this (wall clock)',
    'motion_tolerance': 'this much joint motion (rad) counts as moving',
    'start_lead_s': 'trajectory_start stamped: the trajectory starts this long after now '
                    '(ROS clock)',
    'camera_timeout_s': 'no camera frame for this long fails the episode',
    'image_transport': 'raw (sensor_msgs/Image on image) | compressed (CompressedImage on '
                       "image/compressed, jpeg or png as image_transport's plugin sends it)",
    'table_corners_px': 'pixels of the table corners (0, 0), (5, 0), (5, 5), (0, 5) as x, y '
                        "pairs (raed calibrate); all 0: the stand-in camera's",
    'corners_image_size': 'the image size [width, height] the corners were taken in',
    'corners_camera_k': "camera_info's k (9 numbers) when the corners were taken: frames of "
                        'another mode get corners re-derived through it; empty: only a '
                        'resize of the same aspect is followed',
    'object_hsv': "HSV boxes (6 numbers each, OpenCV's scale) of every object; empty: the "
                  "stand-in's colours",
    'interest_hsv': 'HSV boxes of the objects of interest, one per object; empty: the '
                    "stand-in's colours",
    'ground_truth': 'none | camera (objects of interest tracked by their colours)',
    'moved_threshold': 'camera ground truth: an object moved when it moved more than this '
                       '(table units)',
    'camera_frame': CAMERA_FRAME,
    'table_frame': TABLE_FRAME,
    'observation_encoding': OBSERVATION_ENCODING,
    'preflight': 'check arm, camera, calibration and limits before the first arm command; a '
                 'failure exits with status 2 naming the parameter to fix',
    'preflight_timeout_s': "from the first command, wait this long for the arm's controller, "
                           'camera_info and a frame',
    'max_consecutive_failures': 'this many failed episodes in a row with the same cause halt '
                                'the cell (no more arm commands, the run ends); 0: never',
    'state_period_s': 'cell_state is published at least this often',
}

LIVE_CELL_NODE = {
    'real_time_factor': 'simulated seconds per wall second; 0: as fast as possible',
    'image_width': 'camera image width (pixels)',
    'image_height': 'camera image height (pixels)',
    'fps': 'camera frames per simulated second',
    'camera_position': 'camera position [x, y, z] in table units (the table spans [0, 5] x '
                       '[0, 5])',
    'camera_look_at': 'the point [x, y, z] the camera looks at (table units)',
    'camera_fov_deg': 'camera field of view (degrees)',
    'camera_frame': 'frame_id of the camera images',
    'camera_encoding': 'encoding of the image topic, as a lab camera sends it: a name of '
                       'raed_ros.bridge.frames.ENCODINGS (rgb8, bgr8, rgb16, mono8, 32FC1, '
                       'yuv422, yuyv, bayer_rggb8, bayer_grbg16, ...)',
    'camera_compressed': "'' | jpeg | png: also publish sensor_msgs/CompressedImage on "
                         "image/compressed, as image_transport's compressed plugin does "
                         "(format e.g. 'rgb8; jpeg compressed bgr8')",
    'camera_raw': 'publish the image topic; false: image/compressed alone (camera_compressed '
                  'set)',
    'joint_names': JOINT_NAMES,
    'trajectory_controller': 'name of the joint trajectory controller it stands in for',
    'position_controller': 'name of the forward position controller it stands in for',
    'joint_state_hz': 'joint_states messages per simulated second',
    'clock_hz': '/clock messages per simulated second',
}

# Node executable -> its own parameters' descriptions.
NODES = {
    'simulator_node': SIMULATOR_NODE,
    'distraction_node': DISTRACTION_NODE,
    'aurora_node': AURORA_NODE,
    'recorder_node': RECORDER_NODE,
    'episode_bridge_node': EPISODE_BRIDGE_NODE,
    'live_cell_node': LIVE_CELL_NODE,
}
# Every node's own parameter names (not the run config's): a shared params file or
# `raed cell --set` may hold any of them, and each goes to the nodes that declare it.
NODE_PARAMETER_NAMES = frozenset(name for params in NODES.values() for name in params)
