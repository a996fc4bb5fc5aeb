"""Quality and speed of the perception pipeline; the last line printed is one JSON object.

Usage::

    python benchmarks/detector_map.py            # 300 test images, 100 grasp placements
    python benchmarks/detector_map.py --quick    # 20 images, 10 placements, 5 marker views

(``DETECTOR_MAP_QUICK=1`` in the environment is the same as ``--quick``.) The scenes come
from :class:`~fsm_handover.perception.dataset.SceneGenerator` with seed
:data:`SEED`, which no threshold of the detector was tuned on (the detector was developed
on seeds 1000-1001 and 7). Everything is rendered in memory; nothing is written.

Keys of the JSON object:

- ``ap`` (per class), ``map50``: VOC AP@0.5 and its mean over CSE, CSI, RB;
  ``ms_per_image``: median wall-clock time of ``ColorDetector.detect`` per 640x480 image
  [ms] (``cpu_ms_per_image``: the same in process CPU time, OpenCV's worker threads
  included, so it can exceed the wall time; steadier when other jobs share the machine);
- ``cogwheel_correct_rate``: share of whole shafts in the first ``placements`` images
  whose cogwheel end the pipeline (colour detector + grasp estimator) found correctly
  (a missed shaft counts as wrong); ``class_correct_rate`` likewise for CSE/CSI;
- ``grasp_err_mm``: median / p95 / max 3D grasp point error [mm] against
  ``ShaftSpec.giver_grasp_s_m`` on the true shaft pose, with the renderer's camera;
  ``grasp_err_calibrated_mm``: the same with the DLT-calibrated ``K`` and ``T_hand_cam``;
- ``dlt``: reprojection RMS [px], focal length error [%], principal point error [px] and
  camera mount error [mm, deg] of the DLT calibration against the renderer's camera;
- ``marker_err_mm``: median / p95 position error of the ArUco marker in the receiver's
  view at 0.4-1.0 m.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import sys
import time

import numpy as np

SEED = 20240917


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="tiny sizes (a smoke test)")
    parser.add_argument("--images", type=int, default=None, help="test images (default 300)")
    parser.add_argument("--placements", type=int, default=None, help="grasp images (default 100)")
    parser.add_argument("--seed", type=int, default=SEED)
    args = parser.parse_args(argv)
    quick = args.quick or os.environ.get("DETECTOR_MAP_QUICK") == "1"
    n_images = args.images or (20 if quick else 300)
    n_place = min(args.placements or (10 if quick else 100), n_images)
    n_marker = 5 if quick else 30

    import cv2

    from fsm_handover.perception.average_precision import mean_average_precision
    from fsm_handover.perception.calibration_scene import calibrate_giver_camera
    from fsm_handover.perception.color_detector import ColorDetector
    from fsm_handover.perception.dataset import SceneGenerator, progress_bar
    from fsm_handover.perception.evaluation import (
        GraspEvaluation,
        evaluate_grasps,
        evaluate_marker,
    )
    from fsm_handover.perception.grasp_pipeline import giver_grasp_estimator, grasp_candidates

    t_start = time.perf_counter()
    gen = SceneGenerator()
    try:
        cal = calibrate_giver_camera(gen.backend)
        camera_model = (cal.K, cal.T_hand_cam)
        det = ColorDetector()
        det.setup()
        est = giver_grasp_estimator()
        rng = np.random.default_rng(args.seed)
        dets, truths, wall, cpu = [], [], [], []
        trials_true, trials_cal = [], []
        bar = progress_bar(n_images, "render+detect")
        for i in range(n_images):
            s = gen.sample(rng)
            t0, c0 = time.perf_counter(), time.process_time()
            out = det.detect(s.rgb)
            wall.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
            dets.append(out)
            truths.append(list(s.truths))
            if i < n_place:
                cands = [grasp_candidates(det, s.rgb)]
                for store, model in ((trials_true, None), (trials_cal, camera_model)):
                    ev = evaluate_grasps([s], det, est, camera_model=model, candidates=cands)
                    store.extend(dataclasses.replace(t, image=i) for t in ev.trials)
            bar.update()
        bar.close()
        res = mean_average_precision(dets, truths)
        marker = evaluate_marker(gen.backend, n_marker, seed=args.seed)
    finally:
        gen.close()
    g_true = GraspEvaluation(tuple(trials_true)).to_json()
    g_cal = GraspEvaluation(tuple(trials_cal)).to_json()
    summary = cal.summary()
    result = {
        "ap": {k: round(float(v), 4) for k, v in res.ap.items()},
        "map50": round(float(res.map), 4),
        "ms_per_image": round(1000 * float(np.median(wall)), 3),
        "cpu_ms_per_image": round(1000 * float(np.median(cpu)), 3),
        "images": n_images,
        "seed": args.seed,
        "placements": n_place,
        "shafts": g_true["shafts"],
        "cogwheel_correct_rate": g_true["cogwheel_correct_rate"],
        "class_correct_rate": g_true["class_correct_rate"],
        "grasp_err_mm": g_true["grasp_err_mm"],
        "grasp_err_calibrated_mm": g_cal["grasp_err_mm"],
        "dlt": {
            "rms_px": summary["rms_px"],
            "focal_error_pct": summary["focal_error_pct"],
            "cx_error_px": summary["cx_error_px"],
            "cy_error_px": summary["cy_error_px"],
            "position_error_mm": summary["position_error_mm"],
            "rotation_error_deg": summary["rotation_error_deg"],
            "points": summary["points"],
        },
        "marker_err_mm": marker.to_json()["marker_err_mm"],
        "marker_views": marker.to_json()["views"],
        "wall_s": round(time.perf_counter() - t_start, 1),
        "cpu": platform.processor() or platform.machine(),
        "opencv": cv2.__version__,
        "quick": quick,
    }
    print(
        f"mAP@0.5 {result['map50']:.4f}  AP {result['ap']}  {result['ms_per_image']:.2f} ms/image; "
        f"cogwheel {result['cogwheel_correct_rate']}; grasp median "
        f"{result['grasp_err_mm']['median']} mm p95 {result['grasp_err_mm']['p95']} mm "
        f"(calibrated {result['grasp_err_calibrated_mm']['median']} / "
        f"{result['grasp_err_calibrated_mm']['p95']} mm); DLT rms {result['dlt']['rms_px']} px, "
        f"focal {result['dlt']['focal_error_pct']} %; marker median "
        f"{result['marker_err_mm']['median']} mm",
        file=sys.stderr,
    )
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
