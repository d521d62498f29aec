/**:
  ros__parameters:
    scenario: air_hockey
    method: raed
    stochasticity: 0.0
    seed: 100
    distraction_kind: ''
    cell:
      hz: 100
      servo_gain: 0.3
      solver_iterations: 10
      collision_slop: 0.005
      trajectory_samples: 100
      moved_threshold: 0.0125
      arm_self_collision: false
      native_stepping: true
      duration_s: 10.0
    training:
      batch_size: 32
      learning_rate: 0.001
      adam_betas:
      - 0.9
      - 0.999
      max_epochs: 10
      early_stopping: false
      early_stopping_window: 5
      validation_fraction: 0.2
      penalty_weight: 1.0
      warm_start: true
      max_train_samples: 512
      init_output_bias: true
      device: auto
      fast_path: true
      fast_dtype: auto
      inference_chunk: 1024
      threads: null
      kl_bd: sample
    aurora:
      iterations: 180
      batch_size: 256
      target_size: 1000
      first_training_iteration: 10
      training_frequency: 10
      mutation_rate: 0.1
      crossover_rate: 0.1
      eta_mutation: 15.0
      eta_crossover: 15.0
      l_init_factor: 0.5
      l_alpha: 4.0e-05
      l_rebuild_eps: 0.1
      l_rescale_on_training: true
      l_keep_size_on_training: true
      container_update_period: 0
      oracle_no_move_bd: true
      checkpoint_every: 10
      metrics_every: 10
      figures: true
