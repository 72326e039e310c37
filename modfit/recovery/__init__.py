"""modfit.recovery"""
