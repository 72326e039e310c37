"""modfit.likelihood"""
