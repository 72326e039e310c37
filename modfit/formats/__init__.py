"""modfit.formats"""
