"""damperwatch: find failed primary dampers of a two-axle railway bogie.

Data flow: parameters -> model matrices -> state space -> track input ->
simulation -> records -> features -> detectors -> scores.
"""

__version__ = "0.1.0"
