"""The imported weights as a project checkpoint (src/models/weights.py save_weights, atomic): the
whole SegNet, or for VGG16 the encoder alone, or the whole ENet (with its layout), with the sources'
names and sha256 in its metadata."""

from __future__ import annotations

from pathlib import Path

from torch import nn

from src.caffe_import.load import CaffeImport
from src.models.enet import ENet
from src.models.pretrained import file_sha256
from src.models.segnet import SegNet
from src.models.weights import save_weights


class _Encoder(nn.Module):
    """The encoder alone, so that its state dict keeps SegNet's `encoder.*` names."""

    def __init__(self, model: SegNet):
        super().__init__()
        self.encoder = model.encoder


def write_checkpoint(path: str | Path, model: SegNet | ENet, report: CaffeImport, prototxt: str | Path,
                     caffemodel: str | Path) -> None:
    """The imported weights as a project checkpoint ({"model": state dict, ...metadata}, atomically):
    the whole SegNet, or for VGG16 the encoder alone (so that loading it leaves the decoder as it is),
    or the whole ENet with `layout` (as in `model_settings`, which enet_weights.load_enet_pretrained
    checks against models.enet)."""
    source = {"format": "caffe", "network": report.network,
              "prototxt": Path(prototxt).name, "prototxt_sha256": file_sha256(prototxt),
              "caffemodel": Path(caffemodel).name, "caffemodel_sha256": file_sha256(caffemodel)}
    common = {"preprocessing": report.preprocessing, "num_classes": report.num_classes,
              "classifier_reinitialised": report.classifier_reinitialised, "source": source,
              "notes": list(report.notes)}
    if report.network == "enet":
        save_weights(Path(path), model, network="enet", layout=report.layout, **common,
                     model_settings={"preprocessing": report.preprocessing, "layout": report.layout})
        return
    encoder_only = report.network == "vgg16"
    save_weights(Path(path), _Encoder(model) if encoder_only else model, network="segnet", width=report.width,
                 encoder_only=encoder_only, **common)
