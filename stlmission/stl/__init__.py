"""A self-contained Signal Temporal Logic library for multi-drone missions.

- :mod:`~stlmission.stl.formula`: the immutable formula tree and horizons;
- :mod:`~stlmission.stl.parser` / :mod:`~stlmission.stl.printer`: text syntax;
- :mod:`~stlmission.stl.exact`: exact discrete-time robustness with numpy (matches rtamt);
- :mod:`~stlmission.stl.weights`: weighted STL (user preferences);
- :mod:`~stlmission.stl.smooth`: smooth robustness as CasADi expressions (casadi is
  imported lazily, only when compiling).
"""

from stlmission.stl.environment import Box, Environment, Path, Segment
from stlmission.stl.exact import robustness, robustness_signal, robustness_signals
from stlmission.stl.formula import (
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
from stlmission.stl.parser import parse
from stlmission.stl.printer import to_text
from stlmission.stl.smooth import (
    Smoothing,
    SymbolicTrace,
    smooth_robustness,
    smooth_robustness_signal,
)
from stlmission.stl.trace import Trace
from stlmission.stl.weights import strip_weights
from stlmission.stl.windows import sliding_max, sliding_min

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
