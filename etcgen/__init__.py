"""etcgen: time-optimal electronic throttle controller synthesis and firmware generation."""

__version__ = "0.1.0"
