seed: 0
device: cpu
model: segnet
optimizer: sgd
loss: berhu
models:
  segnet:
    width: 0.125
    preprocessing: unit
  enet:
    preprocessing: unit
    layout: torch
  fcn8s:
    width: 0.25
    preprocessing: unit
roughness_branch:
  main_kernel: 5
  skip: true
  block: thesis
  resolution: full
  tap: pool2
inference:
  confidence_threshold: 0.4
segmentation_training:
  epochs: 36
  batch_size: 10
  learning_rate: 0.01
  momentum: 0.9
  weight_decay: 0.0005
  freeze_first_convs: 1
  pretrained:
    segnet: models/pretrained/scenes/segnet/model.pt
    enet: models/pretrained/scenes/enet/model.pt
  augmentation:
    enabled: true
    flip_probability: 0.25
    photometric_probability: 0.25
  lr_schedule: cosine
  checkpoint_rule: best_val
pretraining:
  epochs: 30
  batch_size: 10
  learning_rate: 0.01
  momentum: 0.9
  weight_decay: 0.0005
  val_fraction: 0.15
  augmentation:
    enabled: true
    flip_probability: 0.25
    photometric_probability: 0.25
  lr_schedule: cosine
  checkpoint_rule: best_val
init_comparison:
  network: segnet
  weights:
    cityscapes: null
    sun_rgbd: null
    scenes: models/pretrained/scenes/segnet/model.pt
    materials: models/pretrained/materials/segnet/model.pt
roughness_training:
  network: segnet
  epochs: 16
  batch_size: 25
  clip_grad_norm: 1.0
  augmentation:
    enabled: true
    flip_probability: 0.25
    photometric_probability: 0.25
  features: segmentation
  lr_schedule: cosine
  checkpoint_rule: best_val
  berhu_fraction: 0.005
optimizers:
  sgd:
    learning_rate: 0.02
    momentum: 0.9
    weight_decay: 1.0e-07
  adam:
    learning_rate: 1.0e-07
    betas:
    - 0.9
    - 0.999
    eps: 2.0e-12
    weight_decay: 1.0e-07
  rmsprop:
    learning_rate: 1.0e-07
    alpha: 0.99
    eps: 2.0e-12
    momentum: 0.0
    weight_decay: 1.0e-07
experiments:
  seeds: 5
  segmentation:
  - segmentation_training.epochs=3
  roughness:
  - roughness_training.epochs=3
synthesize:
  ade20k:
    train_images: 240
    val_images: 60
    height:
    - 192
    - 256
    width:
    - 256
    - 384
  opensurfaces:
    photos: 150
    height:
    - 192
    - 256
    width:
    - 256
    - 384
    label_height: 1024
  geomat:
    train_per_class_and_scale: 8
    test_per_class_and_scale: 5
    scales:
    - 100
    - 200
    - 400
    - 800
    patch_size: 100
    height_std_cm:
    - 0.05
    - 8.5
    albedo_contrast: 0.4
    photo_camera_share: 0.25
camera_split:
  images: 120
  size:
  - 480
  - 640
  near_width:
  - 0.45
  - 0.8
  far_row:
  - 0.0
  - 0.3
  white_balance: 0.25
  exposure_stops: 1.0
  blur_sigma:
  - 0.6
  - 1.6
  noise_std:
  - 0.01
  - 0.04
  jpeg_quality:
  - 30
  - 70
terrain:
  path_class: unlabelled
  min_terrain_fraction: 0.1
  height: 96
  width: 192
  train_fraction: 0.65
  on_bad_file: skip
  selection:
    images: 300
    balance: uniform
    sources:
      ade20k:
      - sand
      - wood
      - stone
      - metal
      - road_sidewalk
      - grass
      opensurfaces:
      - wood
      - metal
  mapping:
    labels:
    - sand
    - wood
    - stone
    - metal
    - road_sidewalk
    - grass
    - unlabelled
    ade20k:
      sand: sand
      rock, stone: stone
      road, route: road_sidewalk
      sidewalk, pavement: road_sidewalk
      grass: grass
    ade20k_full:
      sand: sand
      rock, stone: stone
      road, route: road_sidewalk
      sidewalk, pavement: road_sidewalk
      grass: grass
    opensurfaces:
      Metal: metal
      Stone: stone
      Wood: wood
      Wood - natural color: wood
      Wood - painted: wood
roughness:
  scales:
  - 400
  - 800
  patch_size: 100
  neighbours: 9
  depth_sign: -1.0
  depth_to_cm: 100.0
  camera: auto
  principal_point_tolerance: 0.1
  crop_field: Location
  mm_per_photo_pixel:
  - 0.05
  - 20.0
  split_folders:
    train: train
    val: test
  histogram_bins: 37
  histogram_max_cm: 3.7
  on_bad_file: skip
export:
  fold_batchnorm: true
  check_size:
  - 192
  - 384
evaluate:
  samples: 4
benchmark:
  models:
  - fcn8s
  - segnet
  - enet
  - segnet_roughness
  - enet_roughness
  sizes:
  - - 256
    - 512
  - - 192
    - 384
  paths:
  - eager
  - folded
  width: 1.0
  warmup: 2
  runs: 10
  threads: null
  device: cpu
report:
  sweeps_dir: reports/sweeps
robot:
  reference_frame:
  - 256
  - 512
  roi:
    top: 64
    left: 64
    height: 192
    width: 384
  roughness_threshold_cm: null
  roughness_cut_cm: 0.3
  majority_fraction: 0.5
  deformable_classes:
  - sand
  - grass
  deformable_fraction: 0.5
  confirm_frames: 3
  hold_distance_m: 1.0
  speed_m_s: 0.5
  frame_rate_hz: 30
  states:
    stretched:
      com_height_m: 0.95
      support_polygon_m2: 0.36
    bent:
      com_height_m: 0.75
      support_polygon_m2: 0.63
traverse:
  frame_size:
  - 128
  - 256
  mm_per_pixel: 6.0
  albedo_contrast: 0.4
  batch_size: 16
  courses:
  - name: default
    seed: 0
    light:
    - 0.4
    - -0.5
    - 1.0
    exposure: 1.0
    segments:
    - name: approach
      terrain: flat
      material: asphalt
      length_m: 1.5
      height_std_cm: 0.05
    - name: rough patch
      terrain: rough
      material: stone
      length_m: 1.5
      height_std_cm: 8.5
    - name: after rough
      terrain: flat
      material: asphalt
      length_m: 2.0
      height_std_cm: 0.05
    - name: grass
      terrain: deformable
      material: grass
      length_m: 1.0
      height_std_cm: 1.0
    - name: after grass
      terrain: flat
      material: asphalt
      length_m: 1.5
      height_std_cm: 0.05
    - name: sand
      terrain: deformable
      material: sand
      length_m: 1.0
      height_std_cm: 0.3
    - name: exit
      terrain: flat
      material: asphalt
      length_m: 1.5
      height_std_cm: 0.05
  - name: stones-sand
    seed: 11
    light:
    - -0.3
    - -0.6
    - 1.0
    exposure: 0.8
    segments:
    - name: start
      terrain: flat
      material: asphalt
      length_m: 1.2
      height_std_cm: 0.05
    - name: stones
      terrain: rough
      material: stone
      length_m: 1.2
      height_std_cm: 6.0
    - name: gap
      terrain: flat
      material: asphalt
      length_m: 0.7
      height_std_cm: 0.05
    - name: sand
      terrain: deformable
      material: sand
      length_m: 1.2
      height_std_cm: 0.3
    - name: boards
      terrain: flat
      material: wood
      length_m: 1.5
      height_std_cm: 0.05
    - name: lawn
      terrain: deformable
      material: grass
      length_m: 0.9
      height_std_cm: 1.0
    - name: exit
      terrain: flat
      material: asphalt
      length_m: 1.5
      height_std_cm: 0.05
  - name: grass-rubble
    seed: 23
    light:
    - 0.6
    - 0.3
    - 1.0
    exposure: 1.2
    segments:
    - name: plate
      terrain: flat
      material: metal
      length_m: 1.2
      height_std_cm: 0.05
    - name: lawn
      terrain: deformable
      material: grass
      length_m: 1.0
      height_std_cm: 1.0
    - name: gap
      terrain: flat
      material: asphalt
      length_m: 0.8
      height_std_cm: 0.05
    - name: rubble
      terrain: rough
      material: stone
      length_m: 1.5
      height_std_cm: 8.0
    - name: road
      terrain: flat
      material: asphalt
      length_m: 2.0
      height_std_cm: 0.05
    - name: sand
      terrain: deformable
      material: sand
      length_m: 0.8
      height_std_cm: 0.3
    - name: exit
      terrain: flat
      material: metal
      length_m: 1.5
      height_std_cm: 0.05
  - name: two-patches
    seed: 37
    light:
    - 0.0
    - -0.8
    - 1.0
    exposure: 0.95
    segments:
    - name: boards
      terrain: flat
      material: wood
      length_m: 1.0
      height_std_cm: 0.05
    - name: long patch
      terrain: rough
      material: stone
      length_m: 2.5
      height_std_cm: 7.0
    - name: gap
      terrain: flat
      material: asphalt
      length_m: 0.6
      height_std_cm: 0.05
    - name: short patch
      terrain: rough
      material: stone
      length_m: 0.8
      height_std_cm: 5.0
    - name: road
      terrain: flat
      material: asphalt
      length_m: 1.5
      height_std_cm: 0.05
    - name: sand
      terrain: deformable
      material: sand
      length_m: 1.0
      height_std_cm: 0.3
    - name: exit
      terrain: flat
      material: asphalt
      length_m: 1.2
      height_std_cm: 0.05
data:
  source: synthetic
  ade20k_root: data/raw/ade20k/ADEChallengeData2016
  ade20k_layout: sceneparsing
  opensurfaces_root: data/raw/opensurfaces
  geomat_root: data/raw/geomat
  camera_root: data/camera
profile: default
