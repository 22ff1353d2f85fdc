"""hecmap: compact self-organizing geometric certainty maps (HEC Kohonen networks) from sonar."""

from __future__ import annotations

__version__ = "0.1.0"
