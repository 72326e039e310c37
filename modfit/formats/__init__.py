"""Behaviour logs: the canonical log, its CSV and MCAP files, and readers of outside data.

Schema: ``docs/log-format.md``.
"""

from modfit.formats.atomic import atomic_write
from modfit.formats.detect import detect_format, read_log, write_log
from modfit.formats.log import BehaviourLog, LogMeta

__all__ = ["BehaviourLog", "LogMeta", "atomic_write", "detect_format", "read_log", "write_log"]
