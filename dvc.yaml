# The pipeline (shared/DESIGN.md). Each stage: its script, the code it runs, the exact params it
# reads from params.yaml (composed from conf/), and its outputs. `dvc repro` rebuilds what changed.
stages:
  synthesize:
    cmd: python -m stages.synthesize
    deps:
      - stages/synthesize.py
      - src/data/synthetic
      - src/data/textures.py
      - src/data/images.py
      - src/data/resources
      - src/data/class_lists.py
      - src/data/geomat.py
      - src/data/inventory.py
      - src/stage.py
      - src/params.py
      - src/errors.py
      - src/atomic.py
    params:
      - seed
      - synthesize
    outs:
      - data/raw

  build_terrain:
    cmd: python -m stages.build_terrain
    deps:
      - stages/build_terrain.py
      - src/data/terrain_dataset.py
      - src/data/ade20k.py
      - src/data/opensurfaces.py
      - src/data/labels.py
      - src/data/weights.py
      - src/data/images.py
      - src/data/inventory.py
      - src/data/class_lists.py
      - src/stage.py
      - src/params.py
      - src/errors.py
      - src/atomic.py
      - ${terrain.mapping}
      - ${data.ade20k_root}
      - ${data.opensurfaces_root}
    params:
      - seed
      - terrain
      - data.ade20k_root
      - data.ade20k_layout
      - data.opensurfaces_root
    outs:
      - data/terrain

  build_roughness:
    cmd: python -m stages.build_roughness
    deps:
      - stages/build_roughness.py
      - src/data/roughness_dataset.py
      - src/data/roughness.py
      - src/data/geomat.py
      - src/data/inventory.py
      - src/stage.py
      - src/params.py
      - src/errors.py
      - src/atomic.py
      - ${data.geomat_root}
    params:
      - roughness
      - data.geomat_root
    outs:
      - data/roughness

  # Training checkpoints live in checkpoints/ (git-ignored, not DVC outputs, so `dvc repro` keeps
  # them): a killed run resumes from its last epoch; a checkpoint of other settings is ignored.
  train_segmentation:
    foreach: [segnet, enet]
    do:
      cmd: python -m stages.train_segmentation --network ${item}
      deps:
        - stages/train_segmentation.py
        - src/train
        - src/models
        - src/metrics.py
        - src/data/torch_datasets.py
        - src/data/augmentation.py
        - src/stage.py
        - src/atomic.py
        - data/terrain
      params:
        - seed
        - models.${item}
        - segmentation_training
        - inference.confidence_threshold
      outs:
        - models/seg/${item}/model.pt
        - models/seg/${item}/summary.json:
            cache: false
      plots:
        - models/seg/${item}/history.tsv:
            cache: false
            x: epoch
            y: val_mean_iou

  train_roughness:
    matrix:
      optimizer: [sgd, adam, rmsprop]
      loss: [berhu, euclidean]
    cmd: python -m stages.train_roughness --optimizer ${item.optimizer} --loss ${item.loss}
    deps:
      - stages/train_roughness.py
      - src/train
      - src/models
      - src/metrics.py
      - src/data/torch_datasets.py
      - src/data/augmentation.py
      - src/stage.py
      - src/atomic.py
      - data/roughness
      - models/seg/segnet/model.pt
    params:
      - seed
      - models.segnet
      - roughness_training
      - roughness_branch
      - optimizers.${item.optimizer}
    outs:
      - models/rough/${item.optimizer}-${item.loss}/model.pt
      - models/rough/${item.optimizer}-${item.loss}/summary.json:
          cache: false
    plots:
      - models/rough/${item.optimizer}-${item.loss}/history.tsv:
          cache: false
          x: epoch
          y: val_rmse
