# @package _global_
# Lighter forms of the roughness branch on ENet, for real time (docs/performance.md), on the ENet that
# `dvc repro` trained, over the seeds: the first up-projection kernels 5x5 (the study's) vs 3x3, and full
# resolution (the study's branch design) vs half (no full-resolution layers, the output upsampled
# bilinearly). Not a thesis figure: it decides whether a lighter branch is as accurate (the study's
# branch is SegNet's; ours on ENet is a new design).
model: enet                       # the branch on models/seg/enet, with the study's optimizer and loss
optimizer: sgd
loss: berhu
roughness_training:
  network: enet
sweep:
  name: enet_branch
  figure: real time (ENet + roughness)
  stages: [roughness]
  segmentation_weights: models/seg/enet/model.pt
  reference: {roughness_branch.resolution: full, roughness_branch.main_kernel: "5"}
hydra:
  sweeper:
    params:
      roughness_branch.resolution: full,half
      roughness_branch.main_kernel: 5,3
      seed: range(0,${experiments.seeds})
