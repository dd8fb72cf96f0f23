"""Files of a run (DESIGN.md §5): checkpoints, trajectory.h5 and series.csv (plain Python)."""

from polysq_cli.io.checkpoint import (CHECKPOINT_NAME, checkpoint_info, checkpoint_problem,
                                      latest_checkpoint, load_checkpoint, save_checkpoint)
from polysq_cli.io.series import SERIES_NAME, SeriesWriter
from polysq_cli.io.trajectory import TRAJECTORY_NAME, TrajectoryWriter, read_trajectory

__all__ = ["CHECKPOINT_NAME", "SERIES_NAME", "TRAJECTORY_NAME", "SeriesWriter",
           "TrajectoryWriter", "checkpoint_info", "checkpoint_problem", "latest_checkpoint",
           "load_checkpoint", "read_trajectory", "save_checkpoint"]
