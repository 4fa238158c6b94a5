"""Whether the CUDA checks of the contracts can run."""

from __future__ import annotations


def cuda_available() -> bool:
    """True when torch sees a CUDA device (the contracts' ``test_cuda`` skip otherwise)."""
    import torch

    return torch.cuda.is_available()
