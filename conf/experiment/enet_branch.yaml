# @package _global_
# The roughness branch on ENet at full resolution (the study's branch design) vs half resolution (no
# full-resolution layers, the output upsampled bilinearly: the real-time design, docs/performance.md),
# on the ENet that `dvc repro` trained, over the seeds. Not a thesis figure: it decides whether the
# lighter branch is as accurate (the study's branch is SegNet's; ours on ENet is a new design).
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
  reference: {roughness_branch.resolution: full}
hydra:
  sweeper:
    params:
      roughness_branch.resolution: full,half
      seed: range(0,${experiments.seeds})
