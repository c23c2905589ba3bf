# @package _global_
# Tiny sizes for the tests: the whole pipeline in seconds.
profile: smoke
synthesize:
  ade20k: {train_images: 10, val_images: 4, height: [48, 64], width: [64, 96]}
  opensurfaces: {photos: 6, height: [48, 64], width: [64, 96], label_height: 128}
  geomat: {train_per_class_and_scale: 1, test_per_class_and_scale: 1}
camera_split: {images: 3, size: [48, 64]}
terrain:
  height: 32
  width: 64
  min_terrain_fraction: 0.05
  selection: {images: 17}         # of 20 candidates: the tests run the selection; 17 keeps every class in both splits
models:
  segnet: {width: 0.125}
  fcn8s: {width: 0.125}
pretraining:
  epochs: 1
  batch_size: 4
segmentation_training:
  epochs: 2
  batch_size: 4
roughness_training:
  epochs: 2
  batch_size: 8
benchmark:
  models: [segnet, enet, segnet_roughness]
  sizes: [[32, 64]]
  width: 0.125
  warmup: 1
  runs: 2
evaluate:
  samples: 2
experiments:                      # two seeds (a spread), one epoch per point
  seeds: 2
  segmentation: [segmentation_training.epochs=1]
  roughness: [roughness_training.epochs=1]
traverse:
  frame_size: [44, 88]              # ROI 33x66 ~ terrain 32x64
