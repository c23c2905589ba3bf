# @package _global_
# The study's sizes and settings (256x512 terrain images, 1375/880 roughness patches), for real data
# and a GPU: `python -m src.params profile=thesis data=real data.ade20k_root=...`.
profile: thesis
