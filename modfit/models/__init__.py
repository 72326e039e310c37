"""modfit.models"""
