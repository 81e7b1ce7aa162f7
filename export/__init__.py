"""Export of tensor stages to ONNX for the robot runtime (not installed with the package).

Needs the ``onnx`` extra (``onnx``, ``onnxruntime``)."""
