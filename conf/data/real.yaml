# Real datasets on disk. Set the roots, e.g.
#   python -m src.params data=real data.ade20k_root=/datasets/ADEChallengeData2016 \
#       data.opensurfaces_root=/datasets/opensurfaces data.geomat_root=/datasets/geomat
source: real
ade20k_root: ???
ade20k_layout: sceneparsing
opensurfaces_root: ???
geomat_root: ???
camera_root: data/camera           # the synthesized camera split, unless you have labelled photos of your own
