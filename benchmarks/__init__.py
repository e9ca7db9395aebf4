"""The maintained benchmarks, each run from the repository root as ``python -m benchmarks.NAME`` (see
benchmarks/README.md); what they share is in :mod:`benchmarks.common`."""
