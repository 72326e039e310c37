"""modfit: simulate, fit and check modular reinforcement-learning models of behaviour."""

__version__ = "0.1.0"
