# @package _global_
# The embedded run of `make repro` on a 2-core CPU: fewer, smaller images than the study.
profile: default
synthesize:
  ade20k: {train_images: 240, val_images: 60, height: [192, 256], width: [256, 384]}
  opensurfaces: {photos: 150, height: [192, 256], width: [256, 384]}
  geomat: {train_per_class_and_scale: 8, test_per_class_and_scale: 5}
terrain:
  height: 128
  width: 256
