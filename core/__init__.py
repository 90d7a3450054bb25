"""Transient's numerical core: a pure library (numpy, scipy, scikit-learn, cvxpy, torch).

It never imports the web, queue or database layers (``api``, ``workers``).
"""
