"""sliderctl: task-space position control of slider-crank mechanisms."""

__version__ = "0.1.0"
