"""aicd: Adaptive Impulse Control daemon."""

__version__ = "0.1.0"
