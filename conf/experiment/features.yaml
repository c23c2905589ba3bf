# @package _global_
# Fig. 6 (Sec. IV-B.2): the branch on the frozen SegNet features that `dvc repro` trained vs the same
# network and branch trained together from random weights, without the appearance features, over the
# seeds. The study explains its under-estimation (0-3.7 cm predicted as 0.05-1.4 cm) by the many flat
# patches and says the features lessen it: compare the range ratio (val_range_ratio) and the errors.
model: segnet                     # the branch on models/seg/segnet, with the study's optimizer and loss,
optimizer: sgd                    #   whatever `model`, `optimizer` and `loss` deploy
loss: berhu
sweep:
  name: features
  figure: Fig. 6
  stages: [roughness]
  segmentation_weights: models/seg/segnet/model.pt
  reference: {roughness_training.features: segmentation}
hydra:
  sweeper:
    params:
      roughness_training.features: segmentation,scratch
      seed: range(0,${experiments.seeds})
