"""What is computed from results and the model: references, spectra, metrics, design, slow flow.

Layer 6 of 8 (``docs/architecture.md``).
"""
