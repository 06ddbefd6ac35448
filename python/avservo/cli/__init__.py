"""The ``avservo`` command line: `main` (the parser and `main()`), the shared
options (`options`) and one module per command. Commands import the tools; nothing
imports the command line.
"""
from __future__ import annotations

from avservo.cli.main import main

__all__ = ["main"]
