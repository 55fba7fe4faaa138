"""A self-contained Signal Temporal Logic library for multi-drone missions.

- :mod:`~stlmission.maths.stl.formula`: the immutable formula tree and horizons;
- :mod:`~stlmission.maths.stl.parser` / :mod:`~stlmission.maths.stl.printer`: text syntax;
- :mod:`~stlmission.maths.stl.exact`: exact discrete-time robustness with numpy (matches rtamt);
- :mod:`~stlmission.maths.stl.weights`: weighted STL (user preferences);
- :mod:`~stlmission.maths.stl.smooth`: smooth robustness as CasADi expressions (casadi is
  imported lazily, only when compiling);
- :mod:`~stlmission.maths.stl.continuous`: robustness between samples (the certificate);
- :mod:`~stlmission.maths.stl.visitor`: the one dispatch over node types that each of
  these semantics fills with its rule per node.
"""

from stlmission.maths.stl.environment import Box, Environment, Path, Segment
from stlmission.maths.stl.exact import robustness, robustness_signal, robustness_signals
from stlmission.maths.stl.formula import (
    Aim,
    Always,
    And,
    Band,
    Compare,
    Dist,
    Eventually,
    FalseF,
    Formula,
    Implies,
    InBox,
    Interval,
    LinExpr,
    Next,
    Not,
    Or,
    OutBox,
    Predicate,
    Signal,
    Speed,
    TrueF,
    Tube,
    Until,
    conj,
    disj,
    horizon_s,
    horizon_samples,
    interval_samples,
)
from stlmission.maths.stl.parser import parse
from stlmission.maths.stl.printer import to_text
from stlmission.maths.stl.smooth import (
    Smoothing,
    SymbolicTrace,
    smooth_robustness,
    smooth_robustness_signal,
)
from stlmission.maths.stl.trace import Trace
from stlmission.maths.stl.weights import strip_weights
from stlmission.maths.stl.windows import sliding_max, sliding_min

__all__ = [
    "Aim",
    "Always",
    "And",
    "Band",
    "Box",
    "Compare",
    "Dist",
    "Environment",
    "Eventually",
    "FalseF",
    "Formula",
    "Implies",
    "InBox",
    "Interval",
    "LinExpr",
    "Next",
    "Not",
    "Or",
    "OutBox",
    "Path",
    "Predicate",
    "Segment",
    "Signal",
    "Smoothing",
    "Speed",
    "SymbolicTrace",
    "Trace",
    "TrueF",
    "Tube",
    "Until",
    "conj",
    "disj",
    "horizon_s",
    "horizon_samples",
    "interval_samples",
    "parse",
    "robustness",
    "robustness_signal",
    "robustness_signals",
    "sliding_max",
    "sliding_min",
    "smooth_robustness",
    "smooth_robustness_signal",
    "strip_weights",
    "to_text",
]
