# @package _global_
# Table B.4: the optimizer x loss grid of the roughness branch, on the SegNet that `dvc repro` trained
# (sweep.segmentation_weights), over the seeds. The thesis's best, SGD + berHu, is the reference.
model: segnet                     # the branches on models/seg/segnet, whatever `model` deploys
sweep:
  name: roughness_grid
  figure: Table B.4
  stages: [roughness]
  segmentation_weights: models/seg/segnet/model.pt
  reference: {optimizer: sgd, loss: berhu}
hydra:
  sweeper:
    params:
      optimizer: sgd,adam,rmsprop
      loss: berhu,euclidean
      seed: range(0,${experiments.seeds})
