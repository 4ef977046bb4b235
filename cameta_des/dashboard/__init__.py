"""The terminal dashboard: a Textual app fed by a live run or a log (see :mod:`.app`)."""

from .app import Dashboard, make_dashboard
from .source import LiveSource, LogSource, Scene, Source
from .state import DashState

__all__ = ["DashState", "Dashboard", "LiveSource", "LogSource", "Scene", "Source",
           "make_dashboard"]
