"""Deprecated: moved to `avservo.cli.simulate`; this alias goes in the next release."""
from ._deprecated import alias

alias(__name__, "avservo.cli.simulate")
