"""modfit.fitting"""
