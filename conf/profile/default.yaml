# @package _global_
# The embedded run of `make repro` on a 2-core CPU: fewer, smaller images than the study.
profile: default
synthesize:
  ade20k: {train_images: 240, val_images: 60, height: [192, 256], width: [256, 384]}
  opensurfaces: {photos: 150, height: [192, 256], width: [256, 384]}
  geomat: {train_per_class_and_scale: 8, test_per_class_and_scale: 5}
terrain:
  height: 96
  width: 192
  # Fewer than the candidates, so that the greedy balance has room to choose, as the study's 1380 of the
  # real releases did (docs/data.md, "Dataset selection").
  selection: {images: 300}
models:
  segnet: {width: 0.125}          # the experiments' width too, so one set of pretrained weights serves both
  fcn8s: {width: 0.25}
# The study fine-tunes from published weights (App. C.1); here from the pretrain stage's stand-ins
# (docs/training.md, "Initial weights"): scenes for both networks, and Fig. C.2 compares scenes with materials.
segmentation_training:
  epochs: 36
  learning_rate: 1.0e-2           # ours, not the study's 1e-3 (docs/training.md); experiment segmentation_lr measures both
  lr_schedule: cosine             # ours: a few epochs settle only with a falling rate (docs/training.md)
  pretrained:
    segnet: models/pretrained/scenes/segnet/model.pt
    enet: models/pretrained/scenes/enet/model.pt
init_comparison:
  weights:
    scenes: models/pretrained/scenes/segnet/model.pt
    materials: models/pretrained/materials/segnet/model.pt
roughness_training:
  epochs: 16
  lr_schedule: cosine
  # Ours, not the study's, both measured (docs/training.md, "The branch on the embedded data"): at the study's
  # c = 0.2 x the step's largest error nearly every pixel is in berHu's L1 part, and the branch fits the
  # median roughness instead of the mean; a small c fits the level. SGD then needs a larger step than the
  # study's converted one to move within the epochs; the gradient clipping keeps the ReLU head alive at it.
  berhu_fraction: 0.005
optimizers:
  sgd: {learning_rate: 2.0e-2}
# The experiments' points at a fraction of the pipeline's training, so that every experiment's seeds stay
# within minutes on 2 cores (docs/training.md, "Experiments", has the measured cost and scores), from the
# pretrain stage's weights. `experiments.segmentation=[]` trains every point as the pipeline does.
experiments:
  segmentation: [segmentation_training.epochs=3]
  roughness: [roughness_training.epochs=3]
traverse:
  frame_size: [128, 256]            # ROI 96x192 = terrain 96x192
