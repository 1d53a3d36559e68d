"""damperwatch: find failed primary dampers of a two-axle railway bogie.

Data flow: parameters -> model matrices -> state space -> track input ->
simulation -> records -> features -> detectors -> scores.
"""

from damperwatch import _lifeline

__all__ = ["__version__"]

#: The package version; the only place it is written (``pyproject.toml`` reads it).
__version__ = "0.1.0"

_lifeline.install()
