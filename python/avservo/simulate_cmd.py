"""Deprecated: moved to `avservo.cli.simulate` (the command line) and `avservo.run.simulate` (the work); this alias goes in the next release."""
from ._deprecated import alias

alias(__name__, "avservo.cli.simulate", "avservo.run.simulate")
