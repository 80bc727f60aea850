"""What a person runs: the HTML report, the thesis reproduction, the explorer and the CLI.

Layer 8 of 8 (``docs/architecture.md``).
"""
