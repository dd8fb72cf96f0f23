"""Orchestration of a time step: dispatch tables, operation lists, triggers (plain Python)."""
