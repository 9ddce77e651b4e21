"""INT8 variant of tandem's drone detector: ONNX Runtime's static quantization (QDQ, per-channel
signed weights, unsigned activations calibrated by min/max on training images letterboxed as the
detector sees them), for every convolution but the head: the head's logits (a score of 0.9 is a
logit of 2.2) and the decoding stay in float. On the held-out set at 416, min/max calibration kept
the float model's accuracy (AP50 0.958 against 0.953); the 99.99th percentile lost some (0.946).

    python models/quantize.py --model models/uav_detector.onnx --data runs/ds --out models/uav_detector_int8.onnx

Whether it keeps the accuracy is for `tandem eval-detector` to say (docs/PERFORMANCE.md).
"""
import argparse
import os
import random

import numpy as np
import onnx
from PIL import Image
from onnxruntime.quantization import CalibrationDataReader, CalibrationMethod, QuantFormat, QuantType, quantize_static
from onnxruntime.quantization.shape_inference import quant_pre_process


def letterbox(path, size):
    """The Rust side's letterbox: scaled to fit (triangle filter), centred on grey 114, CHW in [0, 1]."""
    img = Image.open(path).convert("RGB")
    s = size / max(img.size)
    nw, nh = round(img.size[0] * s), round(img.size[1] * s)
    canvas = Image.new("RGB", (size, size), (114, 114, 114))
    canvas.paste(img.resize((nw, nh), Image.BILINEAR), ((size - nw) // 2, (size - nh) // 2))
    return (np.asarray(canvas, dtype=np.float32) / 255.0).transpose(2, 0, 1)[None].copy()


class Images(CalibrationDataReader):
    def __init__(self, paths, size):
        self.it = (({"images": letterbox(p, size)}) for p in paths)

    def get_next(self):
        return next(self.it, None)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", required=True)
    ap.add_argument("--data", required=True, nargs="+", help="`tandem dataset` folders to calibrate on (their train split)")
    ap.add_argument("--out", required=True)
    ap.add_argument("--images", type=int, default=300, help="calibration images")
    ap.add_argument("--size", type=int, default=416)
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    paths = []
    for d in a.data:
        folder = os.path.join(d, "images", "train")
        if not os.path.isdir(folder):
            raise SystemExit(f"--data {d}: no images/train folder (expected a `tandem dataset` folder)")
        paths += [os.path.join(folder, n) for n in sorted(os.listdir(folder)) if n.endswith(".png")]
    random.Random(a.seed).shuffle(paths)
    convs = [n.name for n in onnx.load(a.model).graph.node if n.op_type == "Conv"]
    pre = a.out + ".pre.onnx"
    quant_pre_process(a.model, pre, skip_symbolic_shape=True)
    quantize_static(pre, a.out, Images(paths[: a.images], a.size), quant_format=QuantFormat.QDQ, op_types_to_quantize=["Conv"], nodes_to_exclude=convs[-1:],
                    per_channel=True, activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8, calibrate_method=CalibrationMethod.MinMax)
    os.remove(pre)
    print(f"wrote {a.out} ({os.path.getsize(a.out) / 1e6:.2f} MB) from {a.model}, calibrated on {min(a.images, len(paths))} images")


if __name__ == "__main__":
    main()
