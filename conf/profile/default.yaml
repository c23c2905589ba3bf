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
models:
  segnet: {width: 0.25}
  fcn8s: {width: 0.25}
segmentation_training:
  epochs: 12
  learning_rate: 1.0e-2           # no pretrained weights here: from scratch, the higher rate of Fig. B.4
roughness_training:
  epochs: 8
