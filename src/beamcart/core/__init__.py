"""Foundations every other layer uses: the version, files and output folders, executors.

Layer 1 of 8 (``docs/architecture.md``). Imports nothing else of beamcart.
"""
