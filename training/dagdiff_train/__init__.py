"""Training and ONNX export for dagdiff's grasp-pair diffusion model (docs/model-contract.md)."""

__version__ = "0.1.0"
