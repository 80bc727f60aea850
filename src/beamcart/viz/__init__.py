"""Figures and movies of results, duck-typed on the result objects.

Layer 3 of 8 (``docs/architecture.md``): below the results, so that each result's ``.plot()``
and ``.animate()`` call down into it; it needs only the model's supports and mode shapes.
"""
