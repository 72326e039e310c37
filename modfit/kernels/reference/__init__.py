"""Plain-Python references of :mod:`modfit.kernels`, one file per kernel file."""
