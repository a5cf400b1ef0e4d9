"""Component physics: every equation of the twin, written once, on floats or numpy arrays.

Nothing in this package imports MuJoCo or pandas.
"""
