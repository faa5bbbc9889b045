"""The cascaded-fidelity MPC controller (:class:`Controller`) and its per-tick parts:
stage parameters (:mod:`~cfmpc.controller.params`), references (:mod:`~cfmpc.controller.
references`, their maths compiled: :mod:`~cfmpc.controller.reference_math`), term writing
(:mod:`~cfmpc.controller.writer`), the warm start's re-expression
(:mod:`~cfmpc.controller.guess`)."""

from cfmpc.controller.core import Controller, make_controller
from cfmpc.controller.params import Linearization
from cfmpc.controller.references import References, Tick, swing_xy_shape
from cfmpc.controller.writer import TermWriter

__all__ = ["Controller", "make_controller", "Linearization", "References", "Tick",
           "TermWriter", "swing_xy_shape"]
