"""Import of the study's Caffe weights into our PyTorch SegNet and ENet, without Caffe (Sec. III-A, App. B.1.2, C.1).

Files: caffemodel.py (wire format), prototxt.py (text format), chain.py, plan.py (SegNet-Tutorial's names),
shapes.py (geometry), batchnorm.py, load.py, enet.py (TimoSaemann/ENet), checkpoint.py, cli.py.
docs/networks.md, "The Caffe weights, without Caffe" and "What the importer reads, and where each fact
was checked", has the details.
"""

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
