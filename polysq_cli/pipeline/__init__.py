"""Stages of a run (packing, discharge), checkpoints and the runner (plain Python)."""
