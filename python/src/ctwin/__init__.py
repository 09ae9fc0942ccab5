"""ctwin from Python: a client of a served twin or a robot over Zenoh (ROS 2 keys, CDR, CRTK
names), and Gymnasium environments (``ctwin.gym``)."""

from .client import Client, CtwinError, Frame, JOINT_NAMES, Lens, RobotLost, ServerExited, State
from .summary import RunSummary, SummaryError
from .twin import Robot, Twin, describe, find_ctwin, free_port

__all__ = [
    "Client",
    "CtwinError",
    "Frame",
    "JOINT_NAMES",
    "Lens",
    "Robot",
    "RobotLost",
    "RunSummary",
    "ServerExited",
    "State",
    "SummaryError",
    "Twin",
    "describe",
    "find_ctwin",
    "free_port",
]
