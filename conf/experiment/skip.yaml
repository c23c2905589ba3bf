# @package _global_
# Fig. B.6: the roughness branch with and without the up-projections' shortcut (skip) branch, on the
# SegNet that `dvc repro` trained, over the seeds; the study's branch (with it) is the reference.
model: segnet                     # the branch on models/seg/segnet, with the study's optimizer and loss,
optimizer: sgd                    #   whatever `model`, `optimizer` and `loss` deploy
loss: berhu
sweep:
  name: skip
  figure: Fig. B.6
  stages: [roughness]
  segmentation_weights: models/seg/segnet/model.pt
  reference: {roughness_branch.skip: "true"}
hydra:
  sweeper:
    params:
      roughness_branch.skip: true,false
      seed: range(0,${experiments.seeds})
