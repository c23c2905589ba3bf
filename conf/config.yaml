# TSRE configuration: the single source of truth (shared/STUDY.md lists every setting).
# params.yaml, which `dvc repro` reads, is composed from this tree:
#   python -m src.params            (rewrite params.yaml after editing conf/)
#   dvc exp run -S profile=smoke    (DVC's Hydra composition does the same)
# Values here are the study's; profile/ scales sizes and counts for the machine at hand.
defaults:
  - _self_
  - data: synthetic
  - profile: default

seed: 0

# Stage synthesize: the embedded default, written in the public on-disk formats (shared/FORMATS.md).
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
    height_std_cm: [0.05, 3.7]      # std of the rendered height fields, times a per-class factor

# Stage build_terrain (Sec. IV-A.1, App. D.1, Table D.1, App. C.3).
terrain:
  mapping: conf/mapping/terrain.yaml
  path_class: unlabelled          # ADE "path" holds sand and road alike: unlabelled | sand | road_sidewalk
  min_terrain_fraction: 0.10      # keep an image when this share of its pixels is terrain (labels 0..5)
  height: 256
  width: 512
  train_fraction: 0.65
  on_bad_file: skip               # skip (count in stats.json) | error (stop at the first bad file)

# Stage build_roughness (Sec. IV-A.2, App. D.2).
roughness:
  scales: [400, 800]              # the study keeps the 400x400 and 800x800 crops only
  patch_size: 100
  neighbours: 9                   # K nearest neighbours of the plane fit
  depth_sign: -1.0                # GeoMat stores depth negative (see README, "GeoMat depth")
  depth_to_cm: 100.0              # depth unit -> cm (GeoMat depth is in metres)
  split_folders: {train: train, val: test}
  histogram_bins: 37
  histogram_max_cm: 3.7
  on_bad_file: skip
