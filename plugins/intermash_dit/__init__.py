"""The conditional Diffusion Transformer generator: model, diffusion process, Lightning training, sampling."""
