"""Static int8 quantisation of an exported ONNX graph for ONNX Runtime on the CPU (docs/performance.md; the
study's networks run in fp32 on a GPU, Table B.1): ONNX Runtime's pre-processing (symbolic shape
inference and graph optimisation, as its quantisation guide advises), then QDQ quantisation with
per-channel int8 weights and uint8 activations whose ranges are calibrated (MinMax) on given inputs.
`keep_edges_float` excludes the first and last layers (per-layer exclusion: the convolutions that read
the image and those that write an output stay fp32), where quantisation error costs most accuracy."""

from __future__ import annotations

import contextlib
import logging
import tempfile
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from src.deploy.export import INPUT_NAME

METHOD = "ONNX Runtime static QDQ: pre-processed graph, per-channel int8 weights, uint8 activations, MinMax"
CONVOLUTIONS = ("Conv", "ConvTranspose")


def edge_convolutions(graph) -> list[str]:
    """Names of the convolutions of ONNX `graph` (a GraphProto) that read its input, and of those whose
    output reaches a graph output through no other convolution (the heads), in graph order."""
    producer = {output: node for node in graph.node for output in node.output}
    inputs = {value.name for value in graph.input}
    edges = {node.name for node in graph.node if node.op_type in CONVOLUTIONS and inputs & set(node.input)}
    pending = [output.name for output in graph.output]
    seen: set[str] = set()
    while pending:
        node = producer.get(pending.pop())
        if node is None or node.name in seen:
            continue
        seen.add(node.name)
        if node.op_type in CONVOLUTIONS:
            edges.add(node.name)
        else:
            pending.extend(node.input)
    return [node.name for node in graph.node if node.name in edges]


def quantize_int8(source: str | Path, target: str | Path, calibration: Iterable[np.ndarray],
                  keep_edges_float: bool = False) -> Path:
    """Write the int8 graph of the fp32 ONNX graph `source` to `target`, its activation ranges calibrated
    on `calibration` (float32 arrays shaped like the graph's input, one batch each); `keep_edges_float`
    leaves the first and last layers (edge_convolutions) in fp32."""
    import onnx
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
        excluded = edge_convolutions(onnx.load(str(prepared)).graph) if keep_edges_float else []
        quantize_static(str(prepared), str(target), Reader(), quant_format=QuantFormat.QDQ, per_channel=True,
                        activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8, nodes_to_exclude=excluded)
    return target
