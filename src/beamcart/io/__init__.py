"""Configs (TOML, ``[physical]`` SI) and sweeps over them.

Layer 7 of 8 (``docs/architecture.md``).
"""
