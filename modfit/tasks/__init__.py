"""modfit.tasks"""
