"""Conditional DiT generator: a token denoiser (``model``) and the diffusion process around it (``diffusion``)."""
