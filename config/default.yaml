# `make run`: one AURORA run through the ROS 2 graph (`raed cell`), sized to finish in a
# few minutes on a 2-core CPU machine. Air hockey (Sec. 4.2), RAED, environment
# stochasticity 0.5 (Sec. 4.2: the random puck appears in any given simulation with 50%
# probability). Everything not set here is the paper's value (raed_ros/paper.py, Tables 1,
# 4, 5). The paper's full budget (Table 1: 15000 iterations) takes days here.
/**:
  ros__parameters:
    scenario: air_hockey
    method: raed
    stochasticity: 0.5
    seed: 0
    aurora:
      # 20 iterations of Table 1's 256 controllers, with Table 1's training schedule
      # (first at iteration 10, then every 10): two trainings.
      iterations: 20
      # Table 1's target of 8000 cannot be approached by 20 x 256 episodes; 1000 lets the
      # threshold L steer the size within the run. l_alpha is scaled so the largest
      # relative step alpha * target stays Table 1's 0.04 (see raed_ros/aurora/config.py).
      target_size: 1000
      l_alpha: 4.0e-05
      # L follows each retrained BD space's scale: 20 iterations are too few for the
      # per-iteration control alone (docs/AURORA.md).
      l_rescale_on_training: true
    cell:
      # Servo gain 0.3 rad/s per rad (Table 5 gives none): the lab's AURORA air-hockey
      # arm, and the gain whose scene matches the paper's description (docs/CELL.md,
      # "Servo gain of the air-hockey cell"; `raed bench scene`). The object
      # arrangement keeps CellConfig's 5 (its 5 s stages need a servo that settles).
      servo_gain: 0.3
    training:
      # Table 4 allows 5000 epochs on the whole collection; RAED-LARGE (Table 3) costs
      # ~9 ms per sample and epoch on one core here, so each training sees at most 512
      # samples for 5 epochs (~20 s). The CPU presets' recipe that learns within such a
      # cap (config/cpu_air_hockey.yaml, docs/investigations/cpu-preset.md): batch 32,
      # lr 1e-3, the output bias started at the mean pixel, the cap as the stopping rule.
      max_epochs: 5
      max_train_samples: 512
      batch_size: 32
      learning_rate: 0.001
      init_output_bias: true
      early_stopping: false
