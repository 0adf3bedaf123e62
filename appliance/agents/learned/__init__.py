"""The `onnx` back-end: a small learned Match agent run by onnxruntime (features.py, backend.py);
its training and ONNX export are a dev-only step (train.py, `make train-match`)."""
