"""modfit.cli"""
