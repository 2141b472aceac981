"""ringsim: autonomous-vehicle formations on a mixed-traffic ring road."""

__version__ = "0.1.0"
