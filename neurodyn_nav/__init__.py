"""neurodyn_nav: neural-dynamics planning and non-time-based tracking for a car-like robot."""

__version__ = '0.1.0'
