# @package _global_
# Fig. B.4: SegNet's mean IoU at learning rates 1e-2 and 1e-3 (SGD at segmentation_training's
# schedule), over the seeds. The study picks 1e-3 (with pretrained weights, its rate constant); the
# default profile fine-tunes at 1e-2 with a cosine schedule.
model: segnet                     # the figure's network, whatever `model` deploys
sweep:
  name: segmentation_lr
  figure: Fig. B.4
  stages: [segmentation]
  reference: {segmentation_training.learning_rate: "1e-3"}
hydra:
  sweeper:
    params:
      segmentation_training.learning_rate: 1e-2,1e-3
      seed: range(0,${experiments.seeds})
