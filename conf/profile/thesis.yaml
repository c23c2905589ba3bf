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
# The study fine-tunes SegNet from its Cityscapes weights and compares them with SUN RGB-D's (Fig. C.2):
# give the converted files (python -m src.models.caffe, docs/training.md "Initial weights") as
# init_comparison.weights.cityscapes=... and .sun_rgbd=...; the first is also train_segmentation's start.
models:
  segnet: {preprocessing: caffe_bgr}     # SegNet-Tutorial's Caffe models take BGR 0-255
segmentation_training:
  pretrained: ${init_comparison.weights.cityscapes}
