"""The command-line face: one typer module per command group, each a thin layer over the Python API."""
