"""One module per command-line command; see :mod:`damperwatch.cli`."""
