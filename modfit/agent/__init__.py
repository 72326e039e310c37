"""The modular agent of Rothkopf & Ballard (2013): MODEL.md sections 1-5."""

from modfit.agent.spec import ModuleSpec, ReplayData

__all__ = ["ModuleSpec", "ReplayData"]
