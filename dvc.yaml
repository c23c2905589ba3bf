# The pipeline (docs/architecture.md). Each stage: its script, the code it runs, the exact params it
# reads from params.yaml (composed from conf/, typed by src/config), and its outputs, at the paths of
# src/paths.py (tests/pipeline/test_dvc_yaml.py checks both lists). `dvc repro` rebuilds what changed.
# Every stage also runs src/config (the settings' schema), src/stage.py, src/errors.py, src/atomic.py,
# src/files.py, src/paths.py and src/terrain_classes.py; those whose outputs the report reads,
# src/outputs.py (their shape).
stages:
  synthesize:
    cmd: python -m stages.synthesize
    deps:
      - stages/synthesize.py
      - src/config
      - src/stage.py
      - src/errors.py
      - src/atomic.py
      - src/files.py
      - src/paths.py
      - src/terrain_classes.py
      - src/data/synthetic
      - src/data/textures.py
      - src/data/portable_math.py
      - src/data/images.py
      - src/data/resources
      - src/data/class_lists.py
      - src/data/geomat.py
      - src/data/patch_camera.py
      - src/data/inventory.py
      - src/data/mat_files.py
    params:
      - seed
      - synthesize
    outs:
      - data/raw

  # The held-out camera split (docs/data.md): terrain scenes of its own, seen by another camera.
  synthesize_camera:
    cmd: python -m stages.synthesize_camera
    deps:
      - stages/synthesize_camera.py
      - src/config
      - src/stage.py
      - src/errors.py
      - src/atomic.py
      - src/files.py
      - src/paths.py
      - src/terrain_classes.py
      - src/data/synthetic
      - src/data/textures.py
      - src/data/portable_math.py
      - src/data/images.py
    params:
      - seed
      - camera_split
    outs:
      - data/camera

  build_terrain:
    cmd: python -m stages.build_terrain
    deps:
      - stages/build_terrain.py
      - src/config
      - src/stage.py
      - src/errors.py
      - src/atomic.py
      - src/files.py
      - src/paths.py
      - src/terrain_classes.py
      - src/outputs.py
      - src/data/terrain_dataset.py
      - src/data/selection.py
      - src/data/ade20k.py
      - src/data/opensurfaces.py
      - src/data/labels.py
      - src/data/weights.py
      - src/data/images.py
      - src/data/inventory.py
      - src/data/mat_files.py
      - src/data/class_lists.py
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
      - src/config
      - src/stage.py
      - src/errors.py
      - src/atomic.py
      - src/files.py
      - src/paths.py
      - src/terrain_classes.py
      - src/data/roughness_dataset.py
      - src/data/roughness.py
      - src/data/geomat.py
      - src/data/patch_camera.py
      - src/data/inventory.py
      - src/data/mat_files.py
      - ${data.geomat_root}
    params:
      - roughness
      - data.geomat_root
    outs:
      - data/roughness

  # The stand-in initial weights (App. C.1; docs/training.md, "Initial weights"): a network trained on a
  # source task of data/raw, without the photos of the terrain val split. The default profile fine-tunes
  # both networks from scenes, and Fig. C.2 compares SegNet from scenes and from materials.
  pretrain:
    foreach:
      scenes-segnet: {task: scenes, network: segnet}
      scenes-enet: {task: scenes, network: enet}
      materials-segnet: {task: materials, network: segnet}
    do:
      cmd: python -m stages.pretrain --task ${item.task} --network ${item.network}
      deps:
        - stages/pretrain.py
        - src/config
        - src/stage.py
        - src/errors.py
        - src/atomic.py
        - src/files.py
        - src/paths.py
        - src/terrain_classes.py
        - src/outputs.py
        - src/train/pretraining.py
        - src/train/loop.py
        - src/train/checkpoint.py
        - src/train/checkpoint_rule.py
        - src/train/history.py
        - src/train/losses.py
        - src/train/optimizers.py
        - src/train/schedule.py
        - src/train/distributed.py
        - src/models
        - src/evaluation/metrics.py
        - src/data/source_tasks.py
        - src/data/ade20k.py
        - src/data/mat_files.py
        - src/data/opensurfaces.py
        - src/data/inventory.py
        - src/data/torch_datasets.py
        - src/data/augmentation.py
        - src/data/labels.py
        - src/data/class_lists.py
        - src/data/images.py
        - ${data.ade20k_root}
        - ${data.opensurfaces_root}
        - data/terrain/val/index.csv   # whose photos the source task leaves out
      params:
        - seed
        - device
        - models.${item.network}
        - pretraining
        - terrain.height
        - terrain.width
        - data.ade20k_root
        - data.ade20k_layout
        - data.opensurfaces_root
      outs:
        - models/pretrained/${item.task}/${item.network}/model.pt
        - models/pretrained/${item.task}/${item.network}/summary.json:
            cache: false
        - models/pretrained/${item.task}/${item.network}/history.tsv:
            cache: false

  # Training checkpoints live in checkpoints/ (git-ignored, not DVC outputs, so `dvc repro` keeps
  # them): a killed run resumes from its last epoch; a checkpoint of other settings is ignored.
  train_segmentation:
    foreach: [segnet, enet]
    do:
      cmd: python -m stages.train_segmentation --network ${item}
      deps:
        - stages/train_segmentation.py
        - src/config
        - src/stage.py
        - src/errors.py
        - src/atomic.py
        - src/files.py
        - src/paths.py
        - src/terrain_classes.py
        - src/outputs.py
        - src/train
        - src/models
        - src/evaluation/metrics.py
        - src/evaluation/predictions.py
        - src/evaluation/baseline.py
        - src/data/torch_datasets.py
        - src/data/augmentation.py
        - src/data/labels.py
        - src/data/class_lists.py
        - src/data/images.py
        - data/terrain
        - models/pretrained/scenes/${item}/model.pt   # the default profile's initial weights
      params:
        - seed
        - device
        - models.${item}
        - segmentation_training
        - inference.confidence_threshold
      outs:
        - models/seg/${item}/model.pt
        - models/seg/${item}/summary.json:
            cache: false
        - models/seg/${item}/history.tsv:
            cache: false

  # Fig. C.2: the network fine-tuned from each weights file of init_comparison.weights at the experiments'
  # sizes (the paths are params: after replacing a file at the same path, dvc repro -f compare_init); with
  # fewer than two given, models/init/comparison.json says which are missing and nothing trains.
  compare_init:
    cmd: python -m stages.compare_init
    deps:
      - stages/compare_init.py
      - src/config
      - src/stage.py
      - src/errors.py
      - src/atomic.py
      - src/files.py
      - src/owned_folder.py
      - src/paths.py
      - src/terrain_classes.py
      - src/outputs.py
      - src/train
      - src/models
      - src/evaluation/metrics.py
      - src/evaluation/predictions.py
      - src/evaluation/baseline.py
      - src/data/torch_datasets.py
      - src/data/augmentation.py
      - src/data/labels.py
      - src/data/class_lists.py
      - src/data/images.py
      - data/terrain
      - models/pretrained/scenes/segnet/model.pt      # the default profile's two initial weights
      - models/pretrained/materials/segnet/model.pt
    params:
      - seed
      - device
      - models
      - segmentation_training
      - inference.confidence_threshold
      - init_comparison
      - experiments.seeds
      - experiments.segmentation
    outs:
      - models/init

  train_roughness:
    matrix:
      optimizer: [sgd, adam, rmsprop]
      loss: [berhu, euclidean]
    cmd: python -m stages.train_roughness --optimizer ${item.optimizer} --loss ${item.loss}
    deps:
      - stages/train_roughness.py
      - src/config
      - src/stage.py
      - src/errors.py
      - src/atomic.py
      - src/files.py
      - src/paths.py
      - src/terrain_classes.py
      - src/outputs.py
      - src/train
      - src/models
      - src/evaluation/metrics.py
      - src/evaluation/predictions.py
      - src/evaluation/baseline.py
      - src/data/torch_datasets.py
      - src/data/augmentation.py
      - src/data/labels.py
      - src/data/class_lists.py
      - src/data/images.py
      - data/roughness
      - models/seg/${model}/model.pt
    params:
      - seed
      - device
      - model
      - models.${model}
      - roughness_training
      - roughness_branch
      - optimizers.${item.optimizer}
    outs:
      - models/rough/${item.optimizer}-${item.loss}/model.pt
      - models/rough/${item.optimizer}-${item.loss}/summary.json:
          cache: false
      - models/rough/${item.optimizer}-${item.loss}/history.tsv:
          cache: false

  # The study's experiments (conf/experiment/<name>.yaml; docs/training.md, "Experiments"): each setting
  # over experiments.seeds seeds, at the sizes experiments.<part> gives, -> experiments/<name>/ (results.csv
  # with each job's seconds, summary.csv over the seeds, sweep.json). Trainings of the same fingerprint
  # are copied, not repeated (src/train/reuse.py). `block` (not a thesis figure) runs by hand only.
  experiment:
    foreach: [networks, augmentation, segmentation_lr, freeze, roughness_grid, skip, kernel_lr, features, tap]
    do:
      cmd: python -m stages.experiment --name ${item}
      deps:
        - stages/experiment.py
        - conf/experiment/${item}.yaml
        - conf/sweep.yaml
        - src/config
        - src/stage.py
        - src/errors.py
        - src/atomic.py
        - src/files.py
        - src/statistics.py
        - src/owned_folder.py
        - src/paths.py
        - src/terrain_classes.py
        - src/outputs.py
        - src/train
        - src/models
        - src/evaluation/metrics.py
        - src/evaluation/predictions.py
        - src/evaluation/baseline.py
        - src/evaluation/camera.py
        - src/evaluation/segmentation.py
        - src/data/torch_datasets.py
        - src/data/augmentation.py
        - src/data/labels.py
        - src/data/class_lists.py
        - src/data/images.py
        - src/data/camera_split.py
        - src/data/inventory.py
        - data/terrain
        - data/roughness
        - ${data.camera_root}          # the held-out camera split the segmentation points are also scored on
        - models/seg/segnet/model.pt   # the network the roughness experiments' branches read
        - models/pretrained/scenes/segnet/model.pt   # the segmentation points' initial weights (default profile)
        - models/pretrained/scenes/enet/model.pt
      params:                          # not model / optimizer / loss: each experiment fixes its own
        - device
        - models
        - roughness_branch
        - inference.confidence_threshold
        - segmentation_training
        - roughness_training
        - optimizers
        - experiments
        - terrain.height
        - terrain.width
        - data.camera_root
      outs:
        - experiments/${item}

  # The model the robot runs: `model` + the `optimizer`-`loss` branch (dvc exp run -S optimizer=adam).
  export_model:
    cmd: python -m stages.export_model
    deps:
      - stages/export_model.py
      - src/config
      - src/stage.py
      - src/errors.py
      - src/atomic.py
      - src/files.py
      - src/paths.py
      - src/terrain_classes.py
      - src/models
      - src/sizes.py
      - src/data/torch_datasets.py
      - src/data/augmentation.py
      - src/data/labels.py
      - src/data/class_lists.py
      - src/data/images.py
      - src/evaluation
      - src/robot/threshold.py
      - data/roughness
      - models/rough/${optimizer}-${loss}/model.pt
    params:
      - seed
      - model
      - models.${model}
      - optimizer
      - loss
      - roughness_training.network
      - roughness_branch
      - inference
      - export
      - robot.roughness_cut_cm
    outs:
      - models/deployed/model.pt
      - models/deployed/model.onnx
      - models/deployed/summary.json:
          cache: false

  # Every trained model on the whole val split (App. D.3): Fig. 2, Table B.3, Table B.4.
  evaluate:
    cmd: python -m stages.evaluate
    deps:
      - stages/evaluate.py
      - src/config
      - src/stage.py
      - src/errors.py
      - src/atomic.py
      - src/files.py
      - src/paths.py
      - src/terrain_classes.py
      - src/outputs.py
      - src/evaluation
      - src/models
      - src/data/torch_datasets.py
      - src/data/augmentation.py
      - src/data/labels.py
      - src/data/class_lists.py
      - src/data/images.py
      - data/terrain
      - data/roughness
      - models/seg/segnet/model.pt
      - models/seg/enet/model.pt
      - models/rough/sgd-berhu/model.pt
      - models/rough/sgd-euclidean/model.pt
      - models/rough/adam-berhu/model.pt
      - models/rough/adam-euclidean/model.pt
      - models/rough/rmsprop-berhu/model.pt
      - models/rough/rmsprop-euclidean/model.pt
    params:
      - seed
      - optimizer
      - loss
      - models.segnet
      - models.enet
      - roughness_training.network
      - roughness_branch
      - inference.confidence_threshold
      - evaluate
    metrics:
      - metrics/segmentation.json:
          cache: false
      - metrics/roughness.json:
          cache: false
    outs:
      - evaluation

  # Both networks on the held-out camera split: how the segmentation carries over to another camera.
  evaluate_camera:
    cmd: python -m stages.evaluate_camera
    deps:
      - stages/evaluate_camera.py
      - src/config
      - src/stage.py
      - src/errors.py
      - src/atomic.py
      - src/files.py
      - src/paths.py
      - src/terrain_classes.py
      - src/outputs.py
      - src/evaluation
      - src/models
      - src/data/camera_split.py
      - src/data/images.py
      - src/data/inventory.py
      - ${data.camera_root}
      - models/seg/segnet/model.pt
      - models/seg/enet/model.pt
    params:
      - seed
      - models.segnet
      - models.enet
      - inference.confidence_threshold
      - terrain.height
      - terrain.width
      - data.camera_root
    metrics:
      - metrics/camera.json:
          cache: false

  # Inference time of the study's networks (Table B.1, Table A.1, Sec. V-B). Its numbers vary from run
  # to run: it is the one output exempt from the byte-for-byte reproducibility check.
  benchmark:
    cmd: python -m stages.benchmark
    deps:
      - stages/benchmark.py
      - src/config
      - src/stage.py
      - src/errors.py
      - src/atomic.py
      - src/files.py
      - src/paths.py
      - src/terrain_classes.py
      - src/outputs.py
      - src/inference/timing.py
      - src/models
    params:
      - seed
      - benchmark
    metrics:
      - metrics/timing.json:
          cache: false

  # A synthetic drive flat -> rough -> flat (and sand / grass) through the deployed model and the CoM
  # policy (Sec. V-C, Fig. 9 / 10): per-frame decisions and the switch latencies.
  traverse:
    cmd: python -m stages.traverse
    deps:
      - stages/traverse.py
      - src/config
      - src/stage.py
      - src/errors.py
      - src/atomic.py
      - src/files.py
      - src/paths.py
      - src/terrain_classes.py
      - src/outputs.py
      - src/robot
      - src/models
      - src/data/textures.py
      - src/data/portable_math.py
      - models/deployed/model.pt
    params:
      - robot
      - traverse
      - seed
      - inference
    outs:
      - traverse
    metrics:
      - metrics/traverse.json:
          cache: false

  # One self-contained HTML file (no network fetches) with the study's tables side by side.
  # Sweeps (reports/sweeps/) are read when present; after a sweep: dvc repro -f report.
  report:
    cmd: python -m stages.report
    deps:
      - stages/report.py
      - src/config
      - src/stage.py
      - src/errors.py
      - src/atomic.py
      - src/files.py
      - src/paths.py
      - src/terrain_classes.py
      - src/outputs.py
      - src/report
      - src/train/sweep_summary.py   # the experiments' tables over the seeds
      - src/train/checkpoint_rule.py # which epoch each training kept, named beside its scores
      - src/train/caffe_solver.py    # the study's settings converted, beside params.yaml's
      - src/statistics.py            # the claims' t-tests and Holm's correction
      - src/colours.py
      - data/raw                     # the data folders' tree digests, beside the committed run's
      - data/camera
      - data/terrain
      - data/roughness
      - reports/reference.json       # the committed run (python -m src.report.reference, in git)
      - metrics/segmentation.json
      - metrics/roughness.json
      - metrics/camera.json
      - metrics/timing.json
      - metrics/traverse.json
      - traverse                     # one <course>.jsonl per course
      - src/robot                    # the traverse files' shapes and the targets
      - evaluation
      - models/seg/segnet/history.tsv
      - models/seg/segnet/summary.json
      - models/seg/enet/history.tsv
      - models/seg/enet/summary.json
      - models/init
      - models/pretrained/scenes/segnet/summary.json      # the stand-ins the default profile starts from
      - models/pretrained/scenes/enet/summary.json
      - models/pretrained/materials/segnet/summary.json
      - experiments/networks
      - experiments/augmentation
      - experiments/segmentation_lr
      - experiments/freeze
      - experiments/roughness_grid
      - experiments/skip
      - experiments/kernel_lr
      - experiments/features
      - experiments/tap
      - models/rough/sgd-berhu/history.tsv
      - models/rough/sgd-berhu/summary.json
      - models/rough/sgd-euclidean/history.tsv
      - models/rough/sgd-euclidean/summary.json
      - models/rough/adam-berhu/history.tsv
      - models/rough/adam-berhu/summary.json
      - models/rough/adam-euclidean/history.tsv
      - models/rough/adam-euclidean/summary.json
      - models/rough/rmsprop-berhu/history.tsv
      - models/rough/rmsprop-berhu/summary.json
      - models/rough/rmsprop-euclidean/history.tsv
      - models/rough/rmsprop-euclidean/summary.json
      - reports/benchmarks         # benchmarks/*.py results (in git, run by hand): the performance section
    params:
      - params.yaml:
    outs:
      - reports/index.html         # 1.8 MB of inline figures: in the DVC cache, not in git

plots:
  - segmentation_val_mean_iou:
      title: "Fig. B.4 (ours): validation mean IoU per epoch"
      template: linear
      x: epoch
      x_label: epoch
      y_label: validation mean IoU
      y:
        models/seg/segnet/history.tsv: val_mean_iou
        models/seg/enet/history.tsv: val_mean_iou
  - roughness_val_rmse:
      title: "Fig. B.6 (ours): roughness validation RMSE (cm) per epoch"
      template: linear
      x: epoch
      x_label: epoch
      y_label: validation RMSE (cm)
      y:
        models/rough/sgd-berhu/history.tsv: val_rmse
        models/rough/sgd-euclidean/history.tsv: val_rmse
        models/rough/adam-berhu/history.tsv: val_rmse
        models/rough/adam-euclidean/history.tsv: val_rmse
        models/rough/rmsprop-berhu/history.tsv: val_rmse
        models/rough/rmsprop-euclidean/history.tsv: val_rmse
