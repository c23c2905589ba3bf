# @package _global_
# Fig. B.7: the first up-projection kernel 5x5 vs 3x3 and the SGD rate one decade apart, on the SegNet
# that `dvc repro` trained, over the seeds. The study's 1e-7 and 1e-6 (Caffe's EuclideanLoss, over 2N)
# are 5e-4 and 5e-3 here (docs/training.md, "From Caffe's settings"); the study's pick, 5x5 at 1e-7, is the reference.
model: segnet                     # the branch on models/seg/segnet with SGD + berHu, whatever is deployed
optimizer: sgd
loss: berhu
sweep:
  name: kernel_lr
  figure: Fig. B.7
  stages: [roughness]
  segmentation_weights: models/seg/segnet/model.pt
  reference: {roughness_branch.main_kernel: "5", optimizers.sgd.learning_rate: "5e-4"}
hydra:
  sweeper:
    params:
      roughness_branch.main_kernel: 5,3
      optimizers.sgd.learning_rate: 5e-4,5e-3
      seed: range(0,${experiments.seeds})
