"""Import of the study's Caffe weights into our PyTorch SegNet, without Caffe: the published SegNet
models (SegNet-Tutorial's model zoo: the Cityscapes and SUN RGB-D weights the thesis starts from,
Sec. III-A, App. C.1) and, for the encoder only, the Caffe VGG16 (`VGG_ILSVRC_16_layers`); and
TimoSaemann/ENet's Cityscapes ENet (App. B.1.2) into our ENet(layout="caffe") (enet.py).

The prototxt gives the structure and the layer parameters, the caffemodel the blobs; layers are
matched by name (SegNet-Tutorial's: conv1_1 ... conv5_3, each with `<name>_bn`, decoder conv5_3_D ...
conv1_2_D, classifier conv1_1_D; see `segnet_plan`), and the prototxt must be the plain chain our
SegNet is: conv -> BN -> ReLU, pooling with its mask, Upsample by that mask, ... (a one-line DataError
names the first layer that is not). Layer parameters are read from the prototxt only, never from the
caffemodel: SegNet-Tutorial's `Scripts/compute_bn_statistics.py` saves its folded weights from a net
it built from the training prototxt, and Layer::ToProto copies each layer's parameters into the file,
so a published file's own bn_param would say LEARN (inferred from those sources, not seen in a file).

Why no protobuf package: the published files need five messages and a dozen fields, all of which
have kept their numbers since 2014, and the caffe.proto of the fork that wrote a file is not always at
hand (forks renumber their own additions: `upsample_param` is 137 in alexgkendall/caffe-segnet and 147
in TimoSaemann/caffe-segnet-cudnn5). Layer parameters are therefore read from the prototxt only.

One responsibility a file:
- caffemodel.py: the `.caffemodel` wire-format reader (BVLC caffe.proto field numbers), a layer's blobs;
- prototxt.py: the `.prototxt` text-format parser and the net definition;
- chain.py: the prototxt as our SegNet's chain of layers;
- plan.py: our SegNet's steps under SegNet-Tutorial's layer names, matched against that chain;
- shapes.py: convolution / pooling / Upsample geometry and the sizes at the input size
  (caffe-segnet pooling_layer.cpp, upsample_layer.cpp);
- batchnorm.py: BN / BatchNorm + Scale values as BatchNorm2d's (caffe-segnet bn_layer.cpp, BVLC
  batch_norm_layer.cpp, SegNet-Tutorial compute_bn_statistics.py);
- load.py: load_caffe, load_caffe_segnet, load_caffe_vgg16 and their report, CaffeImport;
- enet.py: load_caffe_enet, TimoSaemann/ENet's layers walked by name onto our ENet (its own geometry
  checks, dropout and merged-BN forms);
- checkpoint.py: write_checkpoint; cli.py: `python -m src.models.caffe` (src/models/caffe/, the public
  door: it re-exports this package, outside what training runs)."""

from src.caffe_import.caffemodel import V1_LAYER_TYPES, Blob, CaffeLayer, CaffeModel, read_caffemodel
from src.caffe_import.checkpoint import write_checkpoint
from src.caffe_import.cli import main
from src.caffe_import.enet import load_caffe_enet
from src.caffe_import.load import (
    DEFAULT_PREPROCESSING,
    NETWORKS,
    CaffeImport,
    load_caffe,
    load_caffe_segnet,
    load_caffe_vgg16,
)
from src.caffe_import.plan import CLASSIFIER, Target, segnet_plan
from src.caffe_import.prototxt import Identifier, Message, NetDefinition, as_bool, parse_prototxt, read_prototxt

__all__ = [
    "CLASSIFIER", "DEFAULT_PREPROCESSING", "NETWORKS", "V1_LAYER_TYPES", "Blob", "CaffeImport", "CaffeLayer",
    "CaffeModel", "Identifier", "Message", "NetDefinition", "Target", "as_bool", "load_caffe", "load_caffe_enet",
    "load_caffe_segnet",
    "load_caffe_vgg16", "main", "parse_prototxt", "read_caffemodel", "read_prototxt", "segnet_plan",
    "write_checkpoint",
]
