"""Deprecated: moved to `avservo.reproduce.sensing`, `avservo.metrics`; this alias goes in the next release."""
from ._deprecated import alias

alias(__name__, "avservo.reproduce.sensing", "avservo.metrics")
