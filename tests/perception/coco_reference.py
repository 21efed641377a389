"""pycocotools COCOeval as the AP reference (a test-only dependency): AP at IoU 0.5, area "all",
maxDets 100, one category, for detections given per view."""
from __future__ import annotations

import contextlib
import io

import numpy as np
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval


def coco_ap50(det_boxes, det_scores, gt_boxes) -> float:
    """COCOeval's AP50 over views; ``gt_boxes`` rows of NaN mean 'no subject in this view'."""
    images, annotations, results = [], [], []
    for v, gt in enumerate(np.asarray(gt_boxes, np.float64)):
        images.append({"id": v + 1, "width": 84, "height": 84})
        if not np.isnan(gt).any():
            w, h = gt[2] - gt[0], gt[3] - gt[1]
            annotations.append({"id": len(annotations) + 1, "image_id": v + 1, "category_id": 1,
                                "bbox": [float(gt[0]), float(gt[1]), float(w), float(h)],
                                "area": float(w * h), "iscrowd": 0})
        for box, score in zip(np.asarray(det_boxes[v], np.float64).reshape(-1, 4),
                              np.asarray(det_scores[v], np.float64).reshape(-1)):
            results.append({"image_id": v + 1, "category_id": 1, "score": float(score),
                            "bbox": [float(box[0]), float(box[1]),
                                     float(box[2] - box[0]), float(box[3] - box[1])]})
    with contextlib.redirect_stdout(io.StringIO()):
        gt_coco = COCO()
        gt_coco.dataset = {"images": images, "annotations": annotations,
                           "categories": [{"id": 1, "name": "subject"}]}
        gt_coco.createIndex()
        if not results:
            return 0.0
        dt_coco = gt_coco.loadRes(results)
        ev = COCOeval(gt_coco, dt_coco, "bbox")
        ev.params.iouThrs = np.array([0.5])
        ev.params.areaRng = [[0, 1e10]]
        ev.params.areaRngLbl = ["all"]
        ev.params.maxDets = [100]
        ev.evaluate()
        ev.accumulate()
    precision = ev.eval["precision"][0, :, 0, 0, 0]
    return float(precision[precision > -1].mean()) if (precision > -1).any() else -1.0
