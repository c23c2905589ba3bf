# @package _global_
# The study's sizes and settings (256x512 terrain images, 1375/880 roughness patches), for real data
# and a GPU: `python -m src.params profile=thesis data=real data.ade20k_root=...`.
profile: thesis
terrain:
  selection: {images: 1380}       # 1380 images, 65 % train / 35 % val = 897 / 483 (Sec. IV-A.1)
  # ADE "path": the study labelled it, for its "path" labels "contain both sand and road" (Sec. IV-B.1,
  # Fig. 4). The text does not say which class it gave them; road_sidewalk is our pick: a path is a
  # way to walk on, like the sidewalk the study merged with road, while ADE has its own "sand" class.
  path_class: road_sidewalk
# The study fine-tunes each network from its published Caffe weights (App. B.1.2: "Both the models along
# with the pre-trained weights are open-sourced in Caffe") and compares SegNet's Cityscapes and SUN RGB-D
# weights (Fig. C.2). Convert them (python -m src.models.caffe, docs/training.md "Initial weights") into
# these files, or set other paths; a missing or mismatched file stops the training with one line.
init_comparison:
  weights:
    cityscapes: weights/segnet_cityscapes.pt
    sun_rgbd: weights/segnet_sun_rgbd.pt
models:
  segnet: {preprocessing: caffe_bgr}     # SegNet-Tutorial's Caffe models take BGR 0-255
  enet: {preprocessing: caffe_bgr, layout: caffe}   # TimoSaemann/ENet's Cityscapes model, as converted
segmentation_training:
  pretrained:
    segnet: ${init_comparison.weights.cityscapes}
    enet: weights/enet_cityscapes.pt
# The settings of the study's solvers as conf/config.yaml holds them (converted from Caffe,
# src/core/config/caffe_solver.py): this profile overrides none of them.
