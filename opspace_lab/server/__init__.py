"""The browser lab (viser): `serve()` and its parts, the LiveLab simulation thread and the LabApp GUI."""

from .app import LabApp, serve, shutdown
from .lab import LiveLab

__all__ = ["LabApp", "LiveLab", "serve", "shutdown"]
