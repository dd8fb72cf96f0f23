"""Shapes: parameters, presets, exact mass properties and demotion to a contact class."""

from polysq_cli.shapes.mass import MassProperties
from polysq_cli.shapes.presets import PRESET_NAMES, PRESETS
from polysq_cli.shapes.shape import Shape, ShapeError

__all__ = ["MassProperties", "PRESETS", "PRESET_NAMES", "Shape", "ShapeError"]
