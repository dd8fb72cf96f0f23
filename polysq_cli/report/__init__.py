"""Post-processing of run folders: flow-rate tables and plots, pictures of the bed, VTK export.

Reads only what runs write (manifest, resolved config, summaries, CSVs, trajectories); never
imports the engine. Every user-facing failure is a ``ReportError`` with one line of text that
names the file or option and the fix; the CLI prints it and exits with code 2.
"""


class ReportError(Exception):
    """A report, render or export that cannot be made from the given input (one line)."""
