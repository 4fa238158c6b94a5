"""IK from generated geometry to joint angles: batched patch-wise IK (and a global-Chamfer baseline)."""
