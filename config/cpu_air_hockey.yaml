# CPU preset, air_hockey: a documented reduction of Table 1 / Table 4 that trains
# networks which learn, sized so the full sweep fits a 2-core CPU
# (docs/AURORA.md "Presets", docs/investigations/cpu-preset.md).
# Unchanged from the paper: batch of 256 new controllers, SBX / polynomial
# mutation (Table 1), training first at iteration 10 then every 10, the
# networks of Tables 2 / 3, Adam's betas (Table 4).
# Reduced budget: 180 iterations (paper 15000), target size 1000 (paper 8000;
# l_alpha scaled by 8000 / 1000 so the size control reacts as fast, relative
# to the target), each training on at most 512 random members for 10 epochs
# (paper: the whole collection, up to 5000 epochs with early stopping).
# Training changed so that 10 epochs learn (measured: at Table 4's batch 256
# and lr 1e-4 the networks stay at the mean image, prediction error ratio
# ~1.0): batch 32 and lr 1e-3 (8x the Adam steps per epoch at the same cost
# per sample on this CPU, each 10x larger), the decoder's output bias started
# at the mean pixel, and no early stopping (within a 10-epoch cap Table 4's
# 5-epoch rule fires on validation noise; the cap is the stopping rule).
# After each training L is the largest value at which the rebuild keeps
# min(N, target) members (aurora.l_keep_size_on_training): a retrained
# encoder moves members relative to each other, so L taken from the old space's
# scale (aurora.l_rescale_on_training, the earlier preset, still set as the
# fallback) dropped 9-46% of the collection at every training, and RAED's never
# reached its target in 60 iterations (docs/AURORA.md, "L").
# 180 iterations, not the arrangement's 60: at 60 most air-hockey runs had not
# converged and RAED's diversity was still rising; at 180 three of four probe runs
# converged (docs/investigations/180-iterations.md), and the
# sweep's price stays inside the 6 h a scenario sweep may take on 2 cores.
/**:
  ros__parameters:
    scenario: air_hockey
    aurora:
      iterations: 180
      target_size: 1000
      l_alpha: 4.0e-05
      l_rescale_on_training: true
      l_keep_size_on_training: true
    cell:
      # Servo gain 0.3 rad/s per rad (Table 5 gives none): the lab's AURORA air-hockey
      # arm, and the gain whose scene matches the paper's description (docs/CELL.md,
      # "Servo gain of the air-hockey cell"; `raed bench scene`). The object
      # arrangement keeps CellConfig's 5 (its 5 s stages need a servo that settles).
      servo_gain: 0.3
    training:
      max_train_samples: 512
      max_epochs: 10
      batch_size: 32
      learning_rate: 0.001
      init_output_bias: true
      early_stopping: false
