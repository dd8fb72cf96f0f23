"""Simulation state as structures of arrays in plain dataclasses (DESIGN.md §1 rule 4, §3)."""
