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
  # ~380 candidates (280 ADE20K + ~100 OpenSurfaces above 10 % terrain); 300 (~80 %) leaves the greedy
  # balance room to choose, as the study's 1380 of the real releases did (docs/data.md, "Dataset selection").
  selection: {images: 300}
models:
  segnet: {width: 0.25}
  fcn8s: {width: 0.25}
segmentation_training:
  epochs: 12
  learning_rate: 1.0e-2           # no pretrained weights here: from scratch, the higher rate of Fig. B.4
roughness_training:
  epochs: 8
# The experiments' points at a quarter of the pipeline's training (measured on 2 cores, docs/training.md
# "Experiments"): 15 SegNet + 3 ENet and 33 branch trainings of their own (shared points train once) in
# ~15 min, so that `make repro` stays within 30 min. At 4 epochs from scratch the networks barely start
# to segment, and 3 branch epochs stay near the mean baseline: most differences will be within the seed
# spread, which the report says; `experiments.segmentation=[]` trains every point as the pipeline does.
experiments:
  segmentation: [segmentation_training.epochs=4, models.segnet.width=0.125]
  roughness: [roughness_training.epochs=3]
traverse:
  frame_size: [128, 256]            # ROI 96x192 = terrain 96x192
robot:
  # The study's 0.3 cm is on ITS model's output (0.05-1.4 cm predicted for 0-3.7 cm ground truth), and
  # footnote 2 allows rescaling it. The embedded model (sgd-berhu) predicts 0-0.63 cm on GeoMat val
  # (metrics/roughness.json) and ~0.24 cm median on the drive's rough patch, so 0.3 never fires (none of
  # its 90 frames seen as rough). Same
  # place in our range as 0.3 in the study's: (0.3 - 0.05) / (1.4 - 0.05) = 0.185 -> 0.185 x 0.63 = 0.12
  # (docs/robot.md has the frames each value sees as rough).
  roughness_threshold_cm: 0.12
