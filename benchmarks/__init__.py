"""Benchmarks of stlmission (not tests, not installed): one harness and thin modules on it.

Run from a checkout's root, e.g. ``python -m benchmarks.bench --quick``. The package sits
beside ``stlmission`` and is left out of the wheel (``pip install .`` ships
``stlmission*`` only): benchmarks read the checkout's ``missions/`` and ``scenarios/``,
need test-only libraries (rtamt) and write result folders, none of which an installed
package should carry. Tests import them as ``benchmarks.<module>``.
"""
