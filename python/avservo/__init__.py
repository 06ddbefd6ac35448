"""avservo: adaptive visual servoing of robot manipulators without measuring the image velocity.

Quick start::

    import avservo
    res = avservo.simulate(avservo.preset("default"))
    res.e_c, res.tau, res.theta_1, res.V_r
"""

from .api import SIGNAL_NAMES, DivergenceError, Event, Result, arm_open_loop, load_result, simulate, simulate_many
from .controller import Controller
from .plant import CameraPlant, Plant
from .design import Design, design
from .config import (
    PRESETS,
    Config,
    ConfigError,
    dump_config,
    load_config,
    preset,
    provenance,
    with_overrides,
)
from .theory import (
    SDU,
    SPR,
    arm_matrices,
    arm_parameters,
    camera_matrix,
    forward_kinematics,
    regressor,
    resolved_sgn_d,
    resolved_y_c0,
    sdu,
    spr_certificate,
    theta_star,
)

from ._version import __version__ as __version__

__all__ = [
    "CameraPlant", "Config", "ConfigError", "Controller", "Design", "DivergenceError", "Event", "PRESETS", "Plant", "Result", "SDU", "SPR", "SIGNAL_NAMES",
    "arm_matrices", "arm_open_loop", "arm_parameters", "camera_matrix", "design", "dump_config", "forward_kinematics", "load_config",
    "load_result", "preset", "provenance", "regressor", "resolved_sgn_d", "resolved_y_c0", "sdu", "simulate",
    "simulate_many", "spr_certificate", "theta_star",
    "with_overrides",
]
