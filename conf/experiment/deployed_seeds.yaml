# @package _global_
# The deployed trainings' seed spread: SegNet and ENet as `dvc repro` trains them (the profile's sizes, not
# experiments.segmentation's), over experiments.seeds seeds. Not a stage of dvc.yaml: it trains each network
# once per seed at full length (docs/training.md has the measured cost). The report's "Convergence targets" reads its summary from the sweeps folder.
sweep:
  name: deployed_seeds
  figure: seed spread of the deployed trainings
  stages: [segmentation]
  reference: {model: segnet}
hydra:
  sweeper:
    params:
      model: segnet,enet
      seed: range(0,${experiments.seeds})
