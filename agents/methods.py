"""Every controller by name, behind one constructor: ``controller(method, arm, mode, dt)``."""

from __future__ import annotations

from arph.agents.dls import DlsController
from arph.agents.md import MdController
from arph.agents.msma import MsmaParams
from arph.agents.policy import MODES, Controller
from arph.agents.team import msma_team
from arph.sim.arm import Arm

METHODS = ("msma", "md", "dls")


class MethodError(ValueError):
    """An unknown method or a method/mode pair that cannot work."""


def controller(method: str, arm: Arm, mode: str, dt: float, params: MsmaParams | None = None) -> Controller:
    if method not in METHODS:
        raise MethodError(f"unknown method {method!r}; valid: {', '.join(METHODS)}")
    if mode not in MODES:
        raise MethodError(f"unknown mode {mode!r}; valid: {', '.join(MODES)}")
    if method == "msma":
        return msma_team(arm, mode, dt, params or MsmaParams())
    if mode != "model":
        raise MethodError(f"{method} needs the model and the blackboard: use --mode model")
    return MdController(arm, dt) if method == "md" else DlsController(arm, dt)
