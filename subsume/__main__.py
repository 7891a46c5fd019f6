"""``python -m subsume``: the same CLI as the ``subsume`` command (and how the launcher starts children)."""

from .cli.main import app

app(prog_name="subsume")
