"""Grasp synthesis for any registered hand (DexGraspNet energy, batched over objects), filtered in simulation."""
