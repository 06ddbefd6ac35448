"""Deprecated: moved to `avservo.cli.sweep`, `avservo.sweep.progress`; this alias goes in the next release."""
from ._deprecated import alias

alias(__name__, "avservo.cli.sweep", "avservo.sweep.progress", renamed={'_run_with_progress': 'run_with_progress'})
