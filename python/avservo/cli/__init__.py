"""The ``avservo`` command line: :mod:`~avservo.cli.main` (the parser and :func:`main`), the shared
options (:mod:`~avservo.cli.options`) and one module per command. Commands import the tools; nothing
imports the command line.
"""
from __future__ import annotations

from avservo.cli.main import main

__all__ = ["main"]
