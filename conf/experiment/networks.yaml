# @package _global_
# Fig. 2 / Table B.3: SegNet vs ENet, validation mIoU and class-average accuracy, over the seeds.
sweep:
  name: networks
  figure: Fig. 2
  stages: [segmentation]
  reference: {model: segnet}
hydra:
  sweeper:
    params:
      model: segnet,enet
      seed: range(0,${experiments.seeds})
