"""The terminal dashboard: a Textual app fed by records, from a log or from a live run
(``cameta_des.live``, which runs the engine; see :mod:`.app`)."""

from .app import Dashboard, make_dashboard
from .source import LogSource, Scene, Source
from .state import DashState

__all__ = ["DashState", "Dashboard", "LogSource", "Scene", "Source", "make_dashboard"]
