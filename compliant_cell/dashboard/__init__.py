"""The Rerun dashboard: one recording of everything on the cell's bus."""

from .blueprint import blueprint
from .bridge import DashboardConfig, RerunBridge
from .service import DashboardService, open_recording

__all__ = ["DashboardConfig", "DashboardService", "RerunBridge", "blueprint", "open_recording"]
