# The paper's configuration for the air-hockey task: Table 1 exactly (target
# size 8000, 15000 iterations, 256 new controllers per iteration, training at
# iteration 10 then every 10) and Table 4 training (the defaults of the
# training section). GPU territory: see docs/AURORA.md for its cost here.
/**:
  ros__parameters:
    scenario: air_hockey
    aurora:
      iterations: 15000
      target_size: 8000
      batch_size: 256
      first_training_iteration: 10
      training_frequency: 10
      mutation_rate: 0.1
      crossover_rate: 0.1
      eta_mutation: 15.0
      eta_crossover: 15.0
    cell:
      # Servo gain 0.3 rad/s per rad (Table 5 gives none): the lab's AURORA air-hockey
      # arm, and the gain whose scene matches the paper's description (docs/CELL.md,
      # "Servo gain of the air-hockey cell"; `raed bench scene`). The object
      # arrangement keeps CellConfig's 5 (its 5 s stages need a servo that settles).
      servo_gain: 0.3
