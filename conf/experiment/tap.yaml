# @package _global_
# Sec. III-B: "a new branch embodying the roughness module is added to the second pooling layer of the model.
# Adding the module to a deeper layer than a second pooling layer did not improve the regression performance":
# the branch at pool2 (the study's, the reference) vs pool3, on the SegNet that `dvc repro` trained, over the seeds.
model: segnet                     # the branch on models/seg/segnet, with the study's optimizer and loss,
optimizer: sgd                    #   whatever `model`, `optimizer` and `loss` deploy
loss: berhu
sweep:
  name: tap
  figure: Sec. III-B
  stages: [roughness]
  segmentation_weights: models/seg/segnet/model.pt
  reference: {roughness_branch.tap: pool2}
hydra:
  sweeper:
    params:
      roughness_branch.tap: pool2,pool3
      seed: range(0,${experiments.seeds})
