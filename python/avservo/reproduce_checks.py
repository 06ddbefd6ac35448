"""Deprecated: moved to `avservo.reproduce.checks`; this alias goes in the next release."""
from ._deprecated import alias

alias(__name__, "avservo.reproduce.checks")
