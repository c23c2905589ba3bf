# TSRE configuration: the single source of truth (docs/study.md maps each study setting to its key;
# src/core/config/ holds each section's schema: types and range rules).
# params.yaml, which `dvc repro` reads, is composed from this tree:
#   python -m src.params            (rewrite params.yaml after editing conf/)
#   dvc exp run -S profile=smoke    (DVC's Hydra composition does the same)
# Values here are the study's. A profile (conf/profile/) overrides some of them for its machine: sizes
# and counts, and where the embedded data needs other settings, each with its reason. `make repro` runs
# profile=default; params.yaml holds the composed values that run.
defaults:
  - _self_
  - mapping@terrain.mapping: terrain     # conf/mapping/: source classes -> terrain labels (Table D.1)
  - data: synthetic
  - profile: default

seed: 0
device: cpu                       # where training runs: cpu (deterministic) | cuda (one GPU per torchrun process)

# What a single run or a sweep trains (python -m src.sweep model=segnet,enet optimizer=sgd,adam ...).
# The DVC stages train every network and the whole optimizer x loss grid, so the settings of all
# of them live in the tables below (a Hydra group could hold only one at a time).
model: segnet                     # segmentation network: segnet | enet
optimizer: sgd                    # roughness branch optimizer: sgd | adam | rmsprop (Table B.4)
loss: berhu                       # roughness loss: berhu | euclidean

# The networks (App. B.1.2); width scales SegNet's / FCN-8s's channels (1.0 = the published ones).
# `preprocessing`: the input convention of the network's weights, applied as its first layer and kept
# in its weights file and ONNX graph (docs/networks.md): unit (RGB / 255, trained here) | imagenet |
# caffe_bgr (SegNet-Tutorial's Caffe models) | caffe_bgr_mean (the Caffe VGG16). A pretrained file must match it.
models:
  segnet: {width: 1.0, preprocessing: unit}
  enet: {preprocessing: unit, layout: torch}   # layout: torch (ours) | caffe | pytorch_enet (docs/networks.md)
  fcn8s: {width: 1.0, preprocessing: unit}

# The roughness branch (Sec. III-B, App. B.2) and the inference rule (Sec. III-A).
roughness_branch:
  main_kernel: 5                  # first conv of each up-projection's main branch: 5 (study) or 3 (Fig. B.7)
  skip: true                      # the up-projections' shortcut branch (Fig. B.6)
  block: thesis                   # thesis (App. B.2.2: ReLU after both main convs, no BN on the shortcut) | fcrn
  resolution: full                # full (the study) | half: no full-resolution layers, output upsampled (real time)
  tap: pool2                      # where it attaches: pool2 (the study, Sec. III-B) | pool3 (experiment tap)
inference:
  confidence_threshold: 0.4       # max softmax probability below this -> unlabelled (6)

# Segmentation fine-tuning (Sec. III-A, App. B.1.3, App. C).
segmentation_training:
  epochs: 50
  batch_size: 10
  learning_rate: 1.0e-3           # constant (Fig. B.4: 1e-2 peaks lower); the loss is normalised as Caffe's,
  momentum: 0.9                   #   so the study's settings apply as they are (src/core/config/caffe_solver.py)
  weight_decay: 5.0e-4            # the paper's value; App. B.1.3 says 5e-3
  freeze_first_convs: 1           # App. C.1, Fig. C.3: 0, 1 or 2
  pretrained:                     # each network's weights file; null = from scratch (docs/training.md, "Initial weights")
    segnet: null                  #   SegNet / VGG16 (Cityscapes or SUN RGB-D in the study, converted by src.models.caffe)
    enet: null                    #   ENet: PyTorch-ENet's checkpoint or a converted Caffe ENet (models.enet.layout)
  augmentation: {enabled: true, flip_probability: 0.25, photometric_probability: 0.25}
  lr_schedule: constant           # the study's (Caffe's fixed policy) | cosine: ours, towards 0 over the epochs
  checkpoint_rule: best_val       # the weights of the best val mIoU epoch | last (the study does not say; docs/training.md)

# Pretraining, the stand-in for the study's initial weights (App. C.1) when no file is given: stage pretrain
# trains each network on a source task of the raw releases (scenes: ADE20K's own classes, in place of
# Cityscapes; materials: OpenSurfaces' substances, in place of SUN RGB-D), without the terrain val split's
# photos -> models/pretrained/<task>/<network>/ (docs/training.md, "Initial weights"). Ours, not the study's.
pretraining:
  epochs: 30
  batch_size: 10
  learning_rate: 1.0e-2
  momentum: 0.9
  weight_decay: 5.0e-4
  val_fraction: 0.15              # of the source photos, held out to score each epoch
  augmentation: {enabled: true, flip_probability: 0.25, photometric_probability: 0.25}
  lr_schedule: cosine
  checkpoint_rule: best_val

# Fig. C.2 (App. C.1): SegNet fine-tuned from each of these weights files (name: path), the rest as in
# segmentation_training; stage compare_init runs it when two or more are set (python -m src.models.caffe
# converts the study's Caffe files: docs/training.md, "Initial weights").
init_comparison:
  network: segnet
  weights: {cityscapes: null, sun_rgbd: null}

# Roughness branch training (Sec. III-B, App. B.2.3), on the frozen segmentation network.
roughness_training:
  network: ${model}               # the network whose weights (models/seg/<network>) the branch reads
  epochs: 50
  batch_size: 25
  clip_grad_norm: 1.0             # a large early step can push the ReLU head off for good (docs/training.md)
  augmentation: {enabled: true, flip_probability: 0.25, photometric_probability: 0.25}
  features: segmentation          # segmentation (the study) | scratch: the network's layers under the branch
                                  #   learn with it from random weights, no appearance features (Fig. 6)
  lr_schedule: constant           # as segmentation_training's
  checkpoint_rule: best_val       # the weights of the lowest val RMSE epoch | last
  berhu_fraction: 0.2             # berHu's c = this x the step's largest error (Sec. III-B; docs/training.md)

# The optimizers of the roughness branch (Table B.4): the study's Caffe settings (lr 1e-7, momentum 0.9,
# weight decay 5e-4 for all three, Sec. III-B) converted to this project's losses by
# src/core/config/caffe_solver.py (docs/training.md, "From Caffe's settings"); a test holds these to it.
optimizers:
  sgd: {learning_rate: 5.0e-4, momentum: 0.9, weight_decay: 1.0e-7}
  adam: {learning_rate: 1.0e-7, betas: [0.9, 0.999], eps: 2.0e-12, weight_decay: 1.0e-7}
  rmsprop: {learning_rate: 1.0e-7, alpha: 0.99, eps: 2.0e-12, momentum: 0.0, weight_decay: 1.0e-7}

# The study's experiments (conf/experiment/<name>.yaml: Fig. 2, 4, 6, B.4, B.6, B.7, C.3, Table B.4), each
# setting over seeds 0 .. seeds - 1 (docs/training.md, "Experiments"). Stage experiment@<name> runs one on
# this configuration and adds to every point the overrides of each part the experiment trains: the sizes
# that fit the profile's time budget (the report lists them); python -m src.sweep +experiment=<name> runs
# it by hand at the sizes given on its command line.
experiments:
  seeds: 5                        # the report's verdicts: paired t-tests over these seeds, Holm-adjusted
  segmentation: []                # e.g. [segmentation_training.epochs=6, models.segnet.width=0.125]
  roughness: []

# Stage synthesize: the embedded default, written in the public on-disk formats (docs/data.md).
synthesize:
  ade20k:
    train_images: 1000
    val_images: 200
    height: [384, 512]          # images vary in size like the real release; [min, max] px
    width: [512, 683]
  opensurfaces:
    photos: 400
    height: [384, 512]
    width: [512, 683]
    label_height: 1024          # the release renders label PNGs 1024 px high (not the photo size)
  geomat:
    train_per_class_and_scale: 37   # x 19 classes x 2 kept scales ~ the study's 1375 train patches
    test_per_class_and_scale: 23    # ~ 880 val patches
    scales: [100, 200, 400, 800]
    patch_size: 100
    height_std_cm: [0.05, 8.5]      # std of the height fields: log-uniform in this range, times a per-class factor;
                                    #   8.5 makes the ground truth span the study's 0-3.7 cm (docs/data.md)
    albedo_contrast: 0.4            # texture contrast of the material colour; 1 = as in the scenes (docs/data.md)
    photo_camera_share: 0.25        # patches whose file holds their photo's camera and crop position

# Stage synthesize_camera: the held-out camera split (docs/data.md, "The held-out camera split"): terrain
# scenes seen by another camera than the training sets' (Sec. IV-A.1 tests on "images collected from mobile
# RGB cameras"). Each photo draws its view and rendering uniformly from these ranges.
camera_split:
  images: 120
  size: [480, 640]                # a phone's VGA frame, 4:3 (the networks see it resized to terrain's size)
  near_width: [0.45, 0.8]         # share of the scene's width the bottom row sees: the ground nearer, magnified
  far_row: [0.0, 0.3]             # the scene row the top row sees (0 = the scene's top)
  white_balance: 0.25             # red and blue gains within 1 +- 0.25
  exposure_stops: 1.0             # exposure within +- 1 stop
  blur_sigma: [0.6, 1.6]          # px: defocus and shake
  noise_std: [0.01, 0.04]         # sensor noise, of the [0, 1] intensities
  jpeg_quality: [30, 70]          # a phone's strong compression

# Stage build_terrain (Sec. IV-A.1, App. D.1, Table D.1, App. C.3).
terrain:
  path_class: unlabelled          # ADE "path" holds sand and road alike: unlabelled | sand | road_sidewalk
  min_terrain_fraction: 0.10      # keep an image when this share of its pixels is terrain (labels 0..5)
  height: 256
  width: 512
  train_fraction: 0.65
  on_bad_file: skip               # skip (count in stats.json) | error (stop at the first bad file;
                                  #   a file without its pair is counted either way)
  selection:                      # which candidates (images above min_terrain_fraction) make the set
    images: 1380                  # in all, before the 65/35 split (Sec. IV-A.1); null = every candidate
    balance: uniform              # uniform: greedy towards equal class shares | random: a seeded subset
    sources:                      # the classes each source labels; its other classes -> unlabelled
      ade20k: [sand, wood, stone, metal, road_sidewalk, grass]
      opensurfaces: [wood, metal] # the study takes only wood and metal from it (Sec. IV-A.1, App. D.1)

# Stage build_roughness (Sec. IV-A.2, App. D.2).
roughness:
  scales: [400, 800]              # the study keeps the 400x400 and 800x800 crops only
  patch_size: 100
  neighbours: 9                   # K nearest neighbours of the plane fit
  depth_sign: -1.0                # GeoMat stores depth negative (docs/data.md, "GeoMat depth")
  depth_to_cm: 100.0              # depth unit -> cm (GeoMat depth is in metres)
  camera: auto                    # what Intrinsics describe: auto | patch | photo (the photo the patch was cut from)
  principal_point_tolerance: 0.1  # auto: a patch camera has its principal point this near the centre (share of size)
  crop_field: Location            # photo cameras: the field with the crop's [x, y] (or [x, y, w, h]) in photo pixels
  mm_per_photo_pixel: [0.05, 20.0]  # plausible ground size of one photo pixel; outside: wrong depth unit or camera
  split_folders: {train: train, val: test}
  histogram_bins: 37
  histogram_max_cm: 3.7
  on_bad_file: skip

# Stage export_model: the selected model (model + optimizer-loss branch) for the robot (Sec. V-B).
export:
  fold_batchnorm: true            # merge BN into the convolutions of the ONNX graph (App. A)
  check_size: [192, 384]          # ONNX vs PyTorch are compared at this size (the robot's bottom crop)

# Stage evaluate (App. D.3): every trained model on the whole val split -> metrics/*.json.
evaluate:
  samples: 4                      # val images (Fig. 3) and roughness patches (Fig. 5) kept for the report

# Stage benchmark (Table B.1, Table A.1, Sec. V.B): batch-1 inference time of the study's networks at
# the published width (time does not depend on the weights), on this machine's device.
benchmark:
  models: [fcn8s, segnet, enet, segnet_roughness, enet_roughness]
  sizes: [[256, 512], [192, 384]]   # the study's input, and the robot's bottom crop (Sec. V-B)
  paths: [eager, folded]            # folded = BN merged into the convolutions (App. A)
  width: 1.0
  warmup: 2
  runs: 10
  threads: null                     # torch threads; null = one per core
  device: cpu                       # cpu | cuda

# Stage report -> reports/index.html (one self-contained file).
report:
  sweeps_dir: reports/sweeps

# The robot application (Sec. V): the region in front of the front wheels and the CoM rule (Sec. V-C).
robot:
  reference_frame: [256, 512]       # the camera frame the ROI is given in (height, width)
  roi: {top: 64, left: 64, height: 192, width: 384}   # the bottom 192x384 crop (Sec. V-B); scaled for other sizes
  roughness_threshold_cm: null      # on the model's output (Sec. V-C, footnote 2); null: the deployed model's
                                    #   own, calibrated on the val split by export_model (docs/robot.md)
  roughness_cut_cm: 0.3             # the calibration's cut on the ground truth: the study's 0.3 cm (Sec. V-C)
  majority_fraction: 0.5            # share of ROI pixels above the threshold that means "rough"
  deformable_classes: [sand, grass] # roughness means little there: the class decides (Sec. V)
  deformable_fraction: 0.5          # share of ROI pixels of those classes that means "rough" too
  confirm_frames: 3                 # hysteresis: frames in a row before flat -> rough switches
  hold_distance_m: 1.0              # after rough -> flat, stay bent while rolling this far ...
  speed_m_s: 0.5                    # ... at this speed (hold time = distance / speed)
  frame_rate_hz: 30                 # camera rate: converts the hold time to frames
  states:
    stretched: {com_height_m: 0.95, support_polygon_m2: 0.36}
    bent: {com_height_m: 0.75, support_polygon_m2: 0.63}

# Stage traverse: the CoM policy over synthetic drives (Sec. V-C, Fig. 9), see src/robot/drive.py.
traverse:
  frame_size: [256, 512]            # camera frame (H, W): its scaled ROI must be terrain.height x width (the
                                    #   segmentation's training size): 256x512 here, 128x256 default, 44x88 smoke
  mm_per_pixel: 6.0                 # ground per pixel (top-down view): inside the roughness training patches'
                                    #   4-8 mm (100 px over 400/800 mm crops)
  albedo_contrast: 0.4              # texture contrast, as synthesize.geomat.albedo_contrast (roughness patches)
  batch_size: 16                    # frames per forward pass (fixed: the same bytes on every run)
  # Each course: its segments in order (terrain is the ground truth the policy should follow), the seed of
  # its ground, the direction towards the light (x right, y down the image, z up) and a gain on brightness.
  # The first is the drive the report draws; the others were written before any was run and are not tuned:
  # each has a flat gap shorter than the hold distance, so a terrain change comes while the hold runs.
  courses:
    - name: default
      seed: 0
      light: [0.4, -0.5, 1.0]
      exposure: 1.0
      segments:
        - {name: approach, terrain: flat, material: asphalt, length_m: 1.5, height_std_cm: 0.05}
        - {name: rough patch, terrain: rough, material: stone, length_m: 1.5, height_std_cm: 8.5}  # GeoMat rough end
        - {name: after rough, terrain: flat, material: asphalt, length_m: 2.0, height_std_cm: 0.05}
        - {name: grass, terrain: deformable, material: grass, length_m: 1.0, height_std_cm: 1.0}
        - {name: after grass, terrain: flat, material: asphalt, length_m: 1.5, height_std_cm: 0.05}
        - {name: sand, terrain: deformable, material: sand, length_m: 1.0, height_std_cm: 0.3}
        - {name: exit, terrain: flat, material: asphalt, length_m: 1.5, height_std_cm: 0.05}
    - name: stones-sand
      seed: 11
      light: [-0.3, -0.6, 1.0]
      exposure: 0.8
      segments:
        - {name: start, terrain: flat, material: asphalt, length_m: 1.2, height_std_cm: 0.05}
        - {name: stones, terrain: rough, material: stone, length_m: 1.2, height_std_cm: 6.0}
        - {name: gap, terrain: flat, material: asphalt, length_m: 0.7, height_std_cm: 0.05}
        - {name: sand, terrain: deformable, material: sand, length_m: 1.2, height_std_cm: 0.3}
        - {name: boards, terrain: flat, material: wood, length_m: 1.5, height_std_cm: 0.05}
        - {name: lawn, terrain: deformable, material: grass, length_m: 0.9, height_std_cm: 1.0}
        - {name: exit, terrain: flat, material: asphalt, length_m: 1.5, height_std_cm: 0.05}
    - name: grass-rubble
      seed: 23
      light: [0.6, 0.3, 1.0]
      exposure: 1.2
      segments:
        - {name: plate, terrain: flat, material: metal, length_m: 1.2, height_std_cm: 0.05}
        - {name: lawn, terrain: deformable, material: grass, length_m: 1.0, height_std_cm: 1.0}
        - {name: gap, terrain: flat, material: asphalt, length_m: 0.8, height_std_cm: 0.05}
        - {name: rubble, terrain: rough, material: stone, length_m: 1.5, height_std_cm: 8.0}
        - {name: road, terrain: flat, material: asphalt, length_m: 2.0, height_std_cm: 0.05}
        - {name: sand, terrain: deformable, material: sand, length_m: 0.8, height_std_cm: 0.3}
        - {name: exit, terrain: flat, material: metal, length_m: 1.5, height_std_cm: 0.05}
    - name: two-patches
      seed: 37
      light: [0.0, -0.8, 1.0]
      exposure: 0.95
      segments:
        - {name: boards, terrain: flat, material: wood, length_m: 1.0, height_std_cm: 0.05}
        - {name: long patch, terrain: rough, material: stone, length_m: 2.5, height_std_cm: 7.0}
        - {name: gap, terrain: flat, material: asphalt, length_m: 0.6, height_std_cm: 0.05}
        - {name: short patch, terrain: rough, material: stone, length_m: 0.8, height_std_cm: 5.0}
        - {name: road, terrain: flat, material: asphalt, length_m: 1.5, height_std_cm: 0.05}
        - {name: sand, terrain: deformable, material: sand, length_m: 1.0, height_std_cm: 0.3}
        - {name: exit, terrain: flat, material: asphalt, length_m: 1.2, height_std_cm: 0.05}
