"""Run directories: the parquet archive of every generation, manifest and checkpoints."""
