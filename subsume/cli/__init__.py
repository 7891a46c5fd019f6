"""The ``subsume`` command line (typer): one module per command group."""
