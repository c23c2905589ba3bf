"""The command line: python -m src.models.caffe --prototxt P --caffemodel W --out ckpt.pt [--classes 6]
[--network segnet|vgg16|enet] [--preprocessing NAME] [--learn-bn] imports the Caffe files and writes a
checkpoint for `segmentation_training.pretrained` (src.models.segnet.load_pretrained; ENet:
src.models.enet_weights.load_enet_pretrained, with models.enet.layout=caffe), atomically, with the
input convention, the sources' names and sha256 in its metadata. An --out that exists and is not a
file the write may replace (a folder, a FIFO, a device, one of the inputs) is refused before the import."""

from __future__ import annotations

import argparse
import os
import stat
from pathlib import Path

from src.caffe_import.checkpoint import write_checkpoint
from src.caffe_import.load import NETWORKS, load_caffe
from src.core.errors import ArgumentParser, DataError, add_debug_flag, one_line_errors
from src.core.files import file_kind
from src.models.preprocessing import PREPROCESSINGS


def _parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(prog="python -m src.models.caffe",
                            description="Import Caffe SegNet / VGG16 weights into a SegNet checkpoint, or "
                                        "TimoSaemann/ENet's into an ENet (layout caffe) one.")
    parser.add_argument("--prototxt", required=True, type=Path, help="the net definition (deploy / inference)")
    parser.add_argument("--caffemodel", required=True, type=Path, help="the weights")
    parser.add_argument("--out", required=True, type=Path, help="the checkpoint to write (.pt)")
    parser.add_argument("--classes", type=int, default=None,
                        help="class count (default: the file's); another count re-initialises the classifier")
    parser.add_argument("--network", choices=NETWORKS, default="segnet",
                        help="segnet: a SegNet-Tutorial model; vgg16: VGG_ILSVRC_16_layers into the encoder; "
                             "enet: TimoSaemann/ENet (enet_deploy.prototxt or enet_deploy_final.prototxt)")
    parser.add_argument("--preprocessing", choices=PREPROCESSINGS, default=None,
                        help="the input convention (default: caffe_bgr for segnet and enet, caffe_bgr_mean for "
                             "vgg16)")
    parser.add_argument("--learn-bn", action="store_true",
                        help="import bn_mode LEARN layers as gamma/beta with running statistics 0/1")
    add_debug_flag(parser)
    return parser


def check_out(out: Path, inputs: tuple[Path, ...]) -> None:
    """DataError unless `out` is absent or a regular file other than the `inputs`: the checkpoint's
    atomic write replaces a file (an older checkpoint, as documented), nothing else."""
    try:
        mode = os.stat(out).st_mode
    except FileNotFoundError:
        return
    if not stat.S_ISREG(mode):
        raise DataError(out, f"not a regular file ({file_kind(mode)}): --out names the checkpoint file to write")
    for source in inputs:
        if os.path.exists(source) and os.path.samefile(out, source):
            raise DataError(out, f"is the input {source}: --out must name another file")


def main(argv: list[str] | None = None) -> None:
    """Import, write the checkpoint, print one line: what was written and the import's summary."""
    parser = _parser()
    args = parser.parse_args(argv)
    if args.classes is not None and args.classes < 1:
        parser.error(f"--classes must be positive, got {args.classes}")
    with one_line_errors("caffe"):
        check_out(args.out, (args.prototxt, args.caffemodel))
        model, _, report = load_caffe(args.prototxt, args.caffemodel, args.network, args.classes,
                                      preprocessing=args.preprocessing, learn_bn=args.learn_bn)
        write_checkpoint(args.out, model, report, args.prototxt, args.caffemodel)
    print(f"wrote {args.out}: {report.summary()}")
