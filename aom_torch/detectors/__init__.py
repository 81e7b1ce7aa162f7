"""Detection sources that run a model on the frames (when a sequence has no detections file).

:class:`~aom_torch.detectors.onnx_detector.OnnxDetector` runs any ONNX object detector with a
YOLO-style output through onnxruntime (``aom map --detector MODEL.onnx``).
"""

from aom_torch.detectors.onnx_detector import COCO80, OnnxDetector, letterbox, nms, read_class_names

__all__ = ["COCO80", "OnnxDetector", "letterbox", "nms", "read_class_names"]
