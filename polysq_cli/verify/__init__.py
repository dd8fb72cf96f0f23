"""Validation cases of the paper, run with the simulator's own engine (``polysq verify``)."""
