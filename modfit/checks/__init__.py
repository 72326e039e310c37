"""modfit.checks"""
