# @package _global_
# Fig. C.3: fine-tuning with the first 0, 1 or 2 convolutions frozen, over the seeds; the study's
# choice (1) is the reference.
model: segnet                     # the figure's network, whatever `model` deploys
sweep:
  name: freeze
  figure: Fig. C.3
  stages: [segmentation]
  reference: {segmentation_training.freeze_first_convs: "1"}
hydra:
  sweeper:
    params:
      segmentation_training.freeze_first_convs: 0,1,2
      seed: range(0,${experiments.seeds})
