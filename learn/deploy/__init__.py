"""Deployment: export (ONNX / .pt2 / parity), model cards, whole-run export, and the runtime.

Nothing is imported here: ``learn.deploy.runtime`` serves ONNX and skops models without
torch, while ``learn.deploy.export`` needs it.
"""
