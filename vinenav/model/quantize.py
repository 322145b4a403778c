"""The path network in 8 bits: ONNX Runtime's static quantization (``--backend int8``).

Weights in int8 per output channel, activations in uint8 per tensor (QDQ format, the scales of
the activations from min-max over calibration frames), the rest of the graph as the fp32
export (``infer.export_onnx``). On this machine's AVX2 cores one pass takes about 0.6 of the
fp32 pass's time; the heatmaps stay within a few hundredths of the fp32 ones (the figures:
docs/perception-results.md, "Within the robot's budget").

The calibration frames are rendered, never read from a dataset: every camera of the robot
mid-lane and near a lane's end in random vineyards of the training seeds (``SEEDS``: 300 on,
the lane views every packaged weights file trained on, never a reserved or a calibration
vineyard; docs/sim.md), each also with its depth zeroed (a D435 in the sun). About 20 s once per
weights file; the result is cached beside the fp32 export.
"""

from __future__ import annotations

import logging
import os
import tempfile
from pathlib import Path

import numpy as np

log = logging.getLogger("vinenav.quantize")

SEEDS = (300, 301, 302, 303, 304, 305)  # training vineyards (lanes0: 300-359), never evaluated on
# the 8-bit file's layout: from /4 the nodes the description is computed from stay in fp32
# (``description_only``), each consumer with its own quantization pair; a cached file of an older
# layout is made again
LAYOUT = 4
PLACES_M = (8.0, 35.0)  # along lane 1, from its start
CAMERAS = ("front", "back", "left", "right")


def calibration_frames(size: tuple[int, int]) -> list[np.ndarray]:
    """Normalized network inputs (1, 4, H, W): the robot's cameras in the training seeds'
    vineyards, as rendered and with the depth zeroed."""
    from vinenav.model.net import fit, normalize
    from vinenav.sim.core import SimOptions, Simulator
    from vinenav.sim.spec import load_spec

    out = []
    for seed in SEEDS:
        for x in PLACES_M:
            sim = Simulator(load_spec(f"random:{seed}"), SimOptions(start_lane=1, start_x_m=x))
            try:
                for f in sim.frames(list(CAMERAS)):
                    rgb, dep = fit(f.rgb.array(), f.depth.array(), size)
                    out.append(normalize(rgb, dep)[None])
                    out.append(normalize(rgb, np.zeros_like(dep))[None])
            finally:
                sim.close()
    return out


def description_only(model) -> list[str]:
    """The names of the nodes of an ONNX graph that its ``description`` output is computed from:
    the stem and the first two residual stages, and the frame's statistics over them (net.py
    ``describe``) that the novelty score reads. They stay in fp32. Quantized, with activation
    ranges set on the calibration frames, they move the novelty of a frame unlike those frames by
    many times (the adapted weights on the dusk field: 0.6 in fp32; 10 all in 8 bits, 2.6 with only
    the statistics in fp32, 0.85 with the stages in fp32 but their outputs' quantization shared
    with the heatmap's path, 0.6 with a pair of its own for each consumer): a novelty ceiling would
    then refuse every path there. They cost a pass 8.6 ms against 7.0 all in 8 bits and 10.5 in fp32
    (160x120, two threads, here)."""
    graph = model.graph
    producer = {o: n for n in graph.node for o in n.output}

    def ancestors(tensor: str) -> set[str]:
        seen, todo = set(), [tensor]
        while todo:
            n = producer.get(todo.pop())
            if n is not None and n.name not in seen:
                seen.add(n.name)
                todo.extend(n.input)
        return seen

    outs = [o.name for o in graph.output]
    if "description" not in outs:
        return []
    return sorted(ancestors("description"))


def quantize(fp32_onnx: str | os.PathLike, out: str | os.PathLike, frames: list[np.ndarray] | None = None) -> Path:
    """``fp32_onnx`` (an export of ``infer.export_onnx``, input ``rgbd``) quantized to ``out``;
    ``frames``: the calibration inputs (default: ``calibration_frames`` at the model's size)."""
    import onnxruntime as ort
    from onnxruntime.quantization import (
        CalibrationDataReader,
        QuantFormat,
        QuantType,
        quant_pre_process,
        quantize_static,
    )

    src, out = Path(fp32_onnx), Path(out)
    if frames is None:
        shape = ort.InferenceSession(str(src), providers=["CPUExecutionProvider"]).get_inputs()[0].shape
        frames = calibration_frames((int(shape[3]), int(shape[2])))

    class Frames(CalibrationDataReader):
        def __init__(self):
            self.it = iter(frames)

        def get_next(self):
            x = next(self.it, None)
            return None if x is None else {"rgbd": x}

    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=out.parent) as tmp:
        pre, q = Path(tmp) / "pre.onnx", Path(tmp) / "int8.onnx"
        quant_pre_process(str(src), str(pre))  # shapes inferred and the graph folded, as quantization wants
        quiet = logging.getLogger().level
        logging.getLogger().setLevel(logging.ERROR)  # its notes on the tensors it leaves in fp32
        try:
            import onnx

            keep_fp32 = description_only(onnx.load(str(pre)))
            quantize_static(str(pre), str(q), Frames(), quant_format=QuantFormat.QDQ, activation_type=QuantType.QUInt8,
                            weight_type=QuantType.QInt8, per_channel=True, nodes_to_exclude=keep_fp32,
                            extra_options={"DedicatedQDQPair": True})
        finally:
            logging.getLogger().setLevel(quiet)
        q.chmod(0o644)
        os.replace(q, out)
    return out
