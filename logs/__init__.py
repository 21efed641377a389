"""Flight logs: MCAP channels and their schemas, the writer, ``curiosity log summary`` and the
Foxglove layout. Callers decide what to log; ``logs`` decides only how, and imports none of the
packages above it.
"""
