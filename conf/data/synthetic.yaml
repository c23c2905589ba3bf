# The embedded default: raw data synthesized by stage `synthesize` into data/raw, in the real formats.
source: synthetic
ade20k_root: data/raw/ade20k/ADEChallengeData2016
ade20k_layout: sceneparsing       # sceneparsing (150-class PNGs) | full (ADE20K full release, *_seg.png)
opensurfaces_root: data/raw/opensurfaces
geomat_root: data/raw/geomat
camera_root: data/camera           # stage synthesize_camera's output
