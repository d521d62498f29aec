# CPU preset, object arrangement: a documented reduction of Table 1 that runs one AURORA
# run in about 2 minutes on a 2-core CPU (docs/AURORA.md, "Presets").
# Unchanged from the paper: batch of 256 new controllers, SBX / polynomial
# mutation (Table 1), training first at iteration 10 then every 10, every
# network and training setting of Table 4 except the two caps below.
# Reduced: 60 iterations (paper 4000), target size 1000 (paper 8000; l_alpha
# scaled by 8000 / 1000 so the size control reacts as fast, relative to the
# target), each training capped at 512 random members and 2 epochs (paper:
# the whole collection, up to 5000 epochs with early stopping).
/**:
  ros__parameters:
    scenario: object_arrangement
    aurora:
      iterations: 60
      target_size: 1000
      l_alpha: 4.0e-05
    training:
      max_train_samples: 512
      max_epochs: 2
