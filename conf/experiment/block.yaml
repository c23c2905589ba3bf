# @package _global_
# App. B.2.2: the up-projection as the thesis describes it (ReLU after both main convolutions, no BN
# on the shortcut) vs FCRN's block, on the SegNet that `dvc repro` trained, over the seeds. Not a
# thesis figure: it decides roughness_branch.block's default (docs/networks.md).
model: segnet                     # the branch on models/seg/segnet, with the study's optimizer and loss,
optimizer: sgd                    #   whatever `model`, `optimizer` and `loss` deploy
loss: berhu
sweep:
  name: block
  figure: App. B.2.2
  stages: [roughness]
  segmentation_weights: models/seg/segnet/model.pt
  reference: {roughness_branch.block: thesis}
hydra:
  sweeper:
    params:
      roughness_branch.block: thesis,fcrn
      seed: range(0,${experiments.seeds})
