"""Experiment grids, profiles, figures, tables, the HTML report, and the command line (top layer)."""
