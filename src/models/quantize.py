"""Static int8 quantisation of an exported ONNX graph for ONNX Runtime on the CPU (docs/performance.md; the
study's networks run in fp32 on a GPU, Table B.1): ONNX Runtime's pre-processing (symbolic shape
inference and graph optimisation, as its quantisation guide advises), then QDQ quantisation with
per-channel int8 weights and uint8 activations whose ranges are calibrated (MinMax) on given inputs."""

from __future__ import annotations

import contextlib
import logging
import tempfile
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from src.models.export import INPUT_NAME

METHOD = "ONNX Runtime static QDQ: pre-processed graph, per-channel int8 weights, uint8 activations, MinMax"


def quantize_int8(source: str | Path, target: str | Path, calibration: Iterable[np.ndarray]) -> Path:
    """Write the int8 graph of the fp32 ONNX graph `source` to `target`, its activation ranges calibrated
    on `calibration` (float32 arrays shaped like the graph's input, one batch each)."""
    from onnxruntime.quantization import CalibrationDataReader, QuantFormat, QuantType, quantize_static
    from onnxruntime.quantization.shape_inference import quant_pre_process

    batches = iter(calibration)

    class Reader(CalibrationDataReader):
        def get_next(self) -> dict | None:
            batch = next(batches, None)
            return None if batch is None else {INPUT_NAME: np.ascontiguousarray(batch, np.float32)}

    source, target = Path(source).resolve(), Path(target).resolve()
    # the pre-processing writes scratch files into the working directory: keep them in a temporary one
    with tempfile.TemporaryDirectory(prefix="tsre-quantize-") as workdir, contextlib.chdir(workdir):
        prepared = Path(workdir) / "prepared.onnx"
        # auto_merge: MaxUnpool and ConvTranspose leave symbolic sizes the inference merges (noting each one)
        logging.getLogger("onnxruntime.tools.symbolic_shape_infer").setLevel(logging.ERROR)
        quant_pre_process(str(source), str(prepared), auto_merge=True)
        quantize_static(str(prepared), str(target), Reader(), quant_format=QuantFormat.QDQ, per_channel=True,
                        activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8)
    return target
