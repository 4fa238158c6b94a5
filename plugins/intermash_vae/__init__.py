"""VAE patch-embedding baseline: each anchor's patch point set encoded by a small PointNet VAE."""
