"""Wall geometry: generated container/hopper/gate meshes and STL import (plain Python, numpy)."""

from polysq_cli.geometry.mesh import build_walls, domain_bounds, hopper_drops, orifice_z
from polysq_cli.geometry.stl import load_stl, save_stl

__all__ = ["build_walls", "domain_bounds", "hopper_drops", "orifice_z", "load_stl", "save_stl"]
