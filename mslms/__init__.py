"""mslms: multispectral LMS active vibration control testbed."""

__version__ = "0.1.0"
