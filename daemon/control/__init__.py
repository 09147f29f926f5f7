"""The control chain of one tick: trajectory → estimator → controller → compensator →
actuator (DESIGN.md §3 steps 3–7), plus the gain tuning of paper §V.

Each stage has ``parse_<stage>(Section) -> <Stage>Config`` (frozen, every key checked)
and ``build_<stage>(cfg, ...)`` returning a fresh stateful object whose hot-path methods
take and return plain floats, read no clock and do no I/O, so the chain can be re-run
bit for bit on logged measurements. See docs/controllers.md, docs/compensator.md and
docs/tuning.md.
"""

from daemon.control.actuator import Actuator, ActuatorConfig, build_actuator, parse_actuator
from daemon.control.compensator import (
    CompensatorConfig,
    build_compensator,
    parse_compensator,
)
from daemon.control.controller import (
    ControllerConfig,
    build_controller,
    controller_warnings,
    parse_controller,
)
from daemon.control.estimator import EstimatorConfig, build_estimator, parse_estimator
from daemon.control.hold import HoldRamp
from daemon.control.model import G_M_S2, SliderModel, parse_slider
from daemon.control.trajectory import (
    Trajectory,
    TrajectoryConfig,
    build_trajectory,
    parse_trajectory,
)
from daemon.control.tuning import Tuning, TuningError, format_tuning, tune, tuning_to_dict

__all__ = [
    "G_M_S2",
    "Actuator",
    "ActuatorConfig",
    "CompensatorConfig",
    "ControllerConfig",
    "EstimatorConfig",
    "HoldRamp",
    "SliderModel",
    "Trajectory",
    "TrajectoryConfig",
    "Tuning",
    "TuningError",
    "build_actuator",
    "build_compensator",
    "build_controller",
    "build_estimator",
    "build_trajectory",
    "controller_warnings",
    "format_tuning",
    "parse_actuator",
    "parse_compensator",
    "parse_controller",
    "parse_estimator",
    "parse_slider",
    "parse_trajectory",
    "tune",
    "tuning_to_dict",
]
