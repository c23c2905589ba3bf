# The pipeline (docs/architecture.md). Each stage: its script, the code it runs, the exact params it
# reads from params.yaml (composed from conf/, typed by src/core/config), and its outputs, at the paths of
# src/core/paths.py (tests/pipeline/test_dvc_yaml.py checks both lists). `dvc repro` rebuilds what changed.
# Every stage runs src/core: the settings, the stage runner, errors, atomic writes, the files' paths and shapes.
# The trainings run the files src/train/code_hash.py finds; no training runs src/caffe_import or src/deploy.
stages:
  synthesize:
    cmd: python -m stages.synthesize
    deps: [stages/synthesize.py, src/core, src/data]
    params: [seed, synthesize]
    outs: [data/raw]

  # The held-out camera split (docs/data.md): terrain scenes of its own, seen by another camera.
  synthesize_camera:
    cmd: python -m stages.synthesize_camera
    deps: [stages/synthesize_camera.py, src/core, src/data]
    params: [seed, camera_split]
    outs: [data/camera]

  build_terrain:
    cmd: python -m stages.build_terrain
    deps: [stages/build_terrain.py, src/core, src/data, "${data.ade20k_root}", "${data.opensurfaces_root}"]
    params: [seed, terrain, data.ade20k_root, data.ade20k_layout, data.opensurfaces_root]
    outs: [data/terrain]

  build_roughness:
    cmd: python -m stages.build_roughness
    deps: [stages/build_roughness.py, src/core, src/data, "${data.geomat_root}"]
    params: [roughness, data.geomat_root]
    outs: [data/roughness]

  # The stand-in initial weights (App. C.1; docs/training.md, "Initial weights"): a network trained on a
  # source task of data/raw, without the photos of the terrain val split (data/terrain/val/index.csv).
  # The default profile fine-tunes both networks from scenes; Fig. C.2 compares SegNet from scenes and materials.
  pretrain:
    foreach:
      scenes-segnet: {task: scenes, network: segnet}
      scenes-enet: {task: scenes, network: enet}
      materials-segnet: {task: materials, network: segnet}
    do:
      cmd: python -m stages.pretrain --task ${item.task} --network ${item.network}
      deps: [stages/pretrain.py, src/core, src/train, src/models, src/evaluation, src/data, "${data.ade20k_root}",
             "${data.opensurfaces_root}", data/terrain/val/index.csv]
      params: [seed, device, "models.${item.network}", pretraining, terrain.height, terrain.width, data.ade20k_root,
               data.ade20k_layout, data.opensurfaces_root]
      outs:
        - models/pretrained/${item.task}/${item.network}/model.pt
        - models/pretrained/${item.task}/${item.network}/summary.json: {cache: false}
        - models/pretrained/${item.task}/${item.network}/history.tsv: {cache: false}

  # Training checkpoints live in checkpoints/ (git-ignored, not DVC outputs, so `dvc repro` keeps
  # them): a killed run resumes from its last epoch; a checkpoint of other settings is ignored. The initial
  # weights are the pretrain stage's (segmentation_training.pretrained, on the default profile).
  train_segmentation:
    foreach: [segnet, enet]
    do:
      cmd: python -m stages.train_segmentation --network ${item}
      deps: [stages/train_segmentation.py, src/core, src/train, src/models, src/evaluation, src/data, data/terrain,
             "models/pretrained/scenes/${item}/model.pt"]
      params: [seed, device, "models.${item}", segmentation_training, inference.confidence_threshold]
      outs:
        - models/seg/${item}/model.pt
        - models/seg/${item}/summary.json: {cache: false}
        - models/seg/${item}/history.tsv: {cache: false}

  # Fig. C.2: the network fine-tuned from each weights file of init_comparison.weights at the experiments'
  # sizes (the paths are params: after replacing a file at the same path, dvc repro -f compare_init); with
  # fewer than two given, models/init/comparison.json says which are missing and nothing trains.
  compare_init:
    cmd: python -m stages.compare_init
    deps: [stages/compare_init.py, src/core, src/train, src/models, src/evaluation, src/data, src/statistics.py,
           data/terrain, models/pretrained/scenes/segnet/model.pt, models/pretrained/materials/segnet/model.pt]
    params: [seed, device, models, segmentation_training, inference.confidence_threshold, init_comparison,
             experiments.seeds, experiments.segmentation]
    outs: [models/init]

  train_roughness:
    matrix:
      optimizer: [sgd, adam, rmsprop]
      loss: [berhu, euclidean]
    cmd: python -m stages.train_roughness --optimizer ${item.optimizer} --loss ${item.loss}
    deps: [stages/train_roughness.py, src/core, src/train, src/models, src/evaluation, src/data, data/roughness,
           "models/seg/${model}/model.pt"]
    params: [seed, device, model, "models.${model}", roughness_training, roughness_branch,
             "optimizers.${item.optimizer}"]
    outs:
      - models/rough/${item.optimizer}-${item.loss}/model.pt
      - models/rough/${item.optimizer}-${item.loss}/summary.json: {cache: false}
      - models/rough/${item.optimizer}-${item.loss}/history.tsv: {cache: false}

  # The study's experiments (conf/experiment/<name>.yaml; docs/training.md, "Experiments"): each setting
  # over experiments.seeds seeds, at the sizes experiments.<part> gives, -> experiments/<name>/ (results.csv
  # with each job's seconds, summary.csv over the seeds, sweep.json). Trainings of the same fingerprint
  # are copied, not repeated (src/train/reuse.py). `block` (not a thesis figure) runs by hand only.
  # The segmentation points are also scored on the camera split; the roughness points' branches read
  # models/seg/segnet. Not model / optimizer / loss among the params: each experiment fixes its own.
  experiment:
    foreach: [networks, augmentation, segmentation_lr, freeze, roughness_grid, skip, kernel_lr, features, tap]
    do:
      cmd: python -m stages.experiment --name ${item}
      deps: [stages/experiment.py, "conf/experiment/${item}.yaml", conf/sweep.yaml, src/core, src/train, src/models,
             src/evaluation, src/data, src/statistics.py, data/terrain, data/roughness, "${data.camera_root}",
             models/seg/segnet/model.pt, models/pretrained/scenes/segnet/model.pt,
             models/pretrained/scenes/enet/model.pt]
      params: [device, models, roughness_branch, inference.confidence_threshold, segmentation_training,
               roughness_training, optimizers, experiments, terrain.height, terrain.width, data.camera_root]
      outs: ["experiments/${item}"]

  # The model the robot runs: `model` + the `optimizer`-`loss` branch (dvc exp run -S optimizer=adam).
  export_model:
    cmd: python -m stages.export_model
    deps: [stages/export_model.py, src/core, src/models, src/deploy, src/sizes.py, src/data, src/evaluation,
           src/robot/threshold.py, data/roughness, "models/rough/${optimizer}-${loss}/model.pt"]
    params: [seed, model, "models.${model}", optimizer, loss, roughness_training.network, roughness_branch, inference,
             export, robot.roughness_cut_cm]
    outs:
      - models/deployed/model.pt
      - models/deployed/model.onnx
      - models/deployed/summary.json: {cache: false}

  # Every trained model on the whole val split (App. D.3): Fig. 2, Table B.3, Table B.4.
  evaluate:
    cmd: python -m stages.evaluate
    deps: [stages/evaluate.py, src/core, src/evaluation, src/models, src/data, data/terrain, data/roughness,
           models/seg, models/rough]
    params: [seed, optimizer, loss, models.segnet, models.enet, roughness_training.network, roughness_branch,
             inference.confidence_threshold, evaluate]
    outs:
      - metrics/segmentation.json: {cache: false}
      - metrics/roughness.json: {cache: false}
      - evaluation

  # Both networks on the held-out camera split: how the segmentation carries over to another camera.
  evaluate_camera:
    cmd: python -m stages.evaluate_camera
    deps: [stages/evaluate_camera.py, src/core, src/evaluation, src/models, src/data, "${data.camera_root}",
           models/seg/segnet/model.pt, models/seg/enet/model.pt]
    params: [seed, models.segnet, models.enet, inference.confidence_threshold, terrain.height, terrain.width,
             data.camera_root]
    outs:
      - metrics/camera.json: {cache: false}

  # Inference time of the study's networks (Table B.1, Table A.1, Sec. V-B). Its numbers vary from run
  # to run: it is the one output exempt from the byte-for-byte reproducibility check.
  benchmark:
    cmd: python -m stages.benchmark
    deps: [stages/benchmark.py, src/core, src/inference/timing.py, src/inference/network_timing.py, src/models]
    params: [seed, benchmark]
    outs:
      - metrics/timing.json: {cache: false}

  # A synthetic drive flat -> rough -> flat (and sand / grass) through the deployed model and the CoM
  # policy (Sec. V-C, Fig. 9 / 10): per-frame decisions and the switch latencies.
  traverse:
    cmd: python -m stages.traverse
    deps: [stages/traverse.py, src/core, src/robot, src/models, src/deploy, src/data, models/deployed/model.pt]
    params: [robot, traverse, seed, inference]
    outs:
      - traverse
      - metrics/traverse.json: {cache: false}

  # The few numbers `dvc metrics show` and `dvc metrics diff` print; the files above hold the detail.
  headline:
    cmd: python -m stages.headline
    deps: [stages/headline.py, src/core, src/report/__init__.py, src/report/headline.py, src/sizes.py,
           src/robot/records.py, metrics/segmentation.json, metrics/roughness.json, metrics/camera.json,
           metrics/timing.json, metrics/traverse.json]
    params: [robot.roi]
    metrics:
      - metrics/headline.json: {cache: false}

  # One self-contained HTML file (no network fetches) with the study's tables side by side. It also reads
  # the data folders (their tree digests), the committed run (reports/reference.json) and the hand-run
  # benchmarks (reports/benchmarks/), both in git. Sweeps (reports/sweeps/) are read when present; after
  # a sweep: dvc repro -f report.
  report:
    cmd: python -m stages.report
    deps: [stages/report.py, src/core, src/report, src/robot, src/statistics.py, src/colours.py, src/sizes.py,
           data/raw, data/camera, data/terrain, data/roughness, metrics, evaluation, traverse, models/pretrained,
           models/seg, models/rough, models/init, experiments, reports/reference.json, reports/benchmarks]
    params:
      - params.yaml:
    outs:
      - reports/index.html         # inline figures: in the DVC cache, not in git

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
