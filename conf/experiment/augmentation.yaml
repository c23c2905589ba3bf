# @package _global_
# Fig. 4: segmentation with and without the photometric augmentation (brightness and contrast,
# I = a I0 + b; the flips stay on), over the seeds; the study's setting (on) is the reference.
model: segnet                     # the figure's network, whatever `model` deploys
sweep:
  name: augmentation
  figure: Fig. 4
  stages: [segmentation]
  reference: {segmentation_training.augmentation.photometric_probability: "0.25"}
hydra:
  sweeper:
    params:
      segmentation_training.augmentation.photometric_probability: 0.25,0.0
      seed: range(0,${experiments.seeds})
