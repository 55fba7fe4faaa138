"""Maths layer: the motion primitive and its limits (:mod:`.dynamics`), braking manoeuvres
(:mod:`.braking`) and Signal Temporal Logic (:mod:`.stl`: formulas, parser, exact and
smooth robustness). Knows nothing of missions, scenes or plans; imports only the kernel.
"""
