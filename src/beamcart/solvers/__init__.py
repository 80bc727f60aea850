"""Integration: tableaux, options, compiled loops, backends, the simulators and ``Result``.

Layer 5 of 8 (``docs/architecture.md``).
"""
