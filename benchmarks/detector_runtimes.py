"""OpenCV DNN against onnxruntime for one ONNX YOLO model; the last line is one JSON object.

Usage::

    python benchmarks/detector_runtimes.py [MODEL.onnx] [--images DIR] [--n 50] [--threads 1]

Default model: the shipped robot-to-robot one. Both runtimes get the same blob (the ``dnn``
plugin's letterbox) of the first ``n`` images of DIR's test split (default: random-pixel
images of 640x480); times are wall-clock per forward pass [ms], median (and p90) of ``n``,
after 3 warm-up passes, and the median process CPU time (``cpu_median``: steadier when
other jobs share the machine; with one thread it is the work done); ``detect_ms``: the
whole :meth:`DnnDetector.detect` (letterbox, forward, decode, NMS) with OpenCV;
``max_abs_diff``: largest difference of the two runtimes' outputs (they must agree);
onnxruntime comes with the ``learn`` extra.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("model", nargs="?")
    ap.add_argument("--images")
    ap.add_argument("--n", type=int, default=50)
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args()
    import cv2
    import onnxruntime as ort

    from fsm_handover.perception.dnn_detector import learned_detector

    det = learned_detector(a.model)
    cv2.setNumThreads(a.threads)
    if a.images:
        from fsm_handover.perception.dataset import load_split

        rgbs = [it.load_rgb() for it in load_split(a.images, "test")[: a.n]]
    else:
        rng = np.random.default_rng(0)
        rgbs = [rng.integers(0, 256, (480, 640, 3), dtype=np.uint8) for _ in range(a.n)]
    blobs = [det.blob(x)[0] for x in rgbs]
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = a.threads
    opts.inter_op_num_threads = 1
    sess = ort.InferenceSession(str(det.model_path), opts, providers=["CPUExecutionProvider"])
    name = sess.get_inputs()[0].name
    net = det._net

    def cv_forward(b):
        net.setInput(b)
        return net.forward()

    def timed(fn, items):
        for b in items[:3]:
            fn(b)
        ts, cpu, outs = [], [], []
        for b in items:
            c0, t0 = time.process_time(), time.perf_counter()
            outs.append(fn(b))
            ts.append(1000.0 * (time.perf_counter() - t0))
            cpu.append(1000.0 * (time.process_time() - c0))
        return (np.array(ts), np.array(cpu)), outs

    t_cv, o_cv = timed(cv_forward, blobs)
    t_ort, o_ort = timed(lambda b: sess.run(None, {name: b})[0], blobs)
    t_det, _ = timed(det.detect, rgbs)
    diff = max(
        float(np.abs(np.asarray(x) - np.asarray(y)).max()) for x, y in zip(o_cv, o_ort, strict=True)
    )

    def stat(t):
        wall, cpu = t
        return {
            "median": round(float(np.median(wall)), 2),
            "p90": round(float(np.percentile(wall, 90)), 2),
            "cpu_median": round(float(np.median(cpu)), 2),
        }

    print(json.dumps({
        "model": str(det.model_path), "input_size_wh": list(det.input_size_wh), "n": len(blobs),
        "threads": a.threads, "opencv_ms": stat(t_cv), "onnxruntime_ms": stat(t_ort),
        "detect_ms": stat(t_det), "opencv": cv2.__version__, "onnxruntime": ort.__version__,
        "max_abs_diff": diff,
    }))


if __name__ == "__main__":
    main()
