"""Deprecated: moved to `avservo.sweep.figures`; this alias goes in the next release."""
from ._deprecated import alias

alias(__name__, "avservo.sweep.figures")
