"""Token datasets: ``intermash encode`` (a representation applied to grasp files, sharded, resumable, DDP)."""
