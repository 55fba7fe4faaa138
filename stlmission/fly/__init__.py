"""Fly a plan on a multirotor model (rotorpy): ``stlmission fly``.

* :mod:`stlmission.fly.vehicle`: parameter sets (Crazyflie, Hummingbird, a derived
  inspection-class quadrotor, or a YAML file) and the thrust/tilt capability checks;
* :mod:`stlmission.fly.flat`: flat outputs of the minimum-jerk primitive up to snap;
* :mod:`stlmission.fly.wind`: ``--wind`` parsing, constant wind and Dryden gusts;
* :mod:`stlmission.fly.flight`: the closed loop per drone, tracking errors and the
  exact robustness of the plan's formula on the flown trajectory;
* :mod:`stlmission.fly.plots`: planned vs flown paths, tracking error, robustness.

rotorpy is an optional extra (``pip install '.[fly]'``) imported only inside the
functions that need it; :func:`require_rotorpy` says how to install it.
"""

from __future__ import annotations

from stlmission.kernel.errors import EnvironmentFailure

INSTALL_HINT = (
    "rotorpy is not installed; install the fly extra: pip install -c constraints.txt '.[fly]'"
)


def require_rotorpy() -> None:
    """Raise :class:`~stlmission.kernel.errors.EnvironmentFailure` (exit 5) when rotorpy is missing.

    The plan and the options may be fine; what is missing is an optional extra of this
    installation, which is the environment's concern, not the input's.
    """
    import importlib.util

    if importlib.util.find_spec("rotorpy") is None:
        raise EnvironmentFailure(INSTALL_HINT)
