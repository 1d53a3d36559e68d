"""One module per command-line command; see :mod:`damperwatch.cli`."""

__all__: list[str] = []
