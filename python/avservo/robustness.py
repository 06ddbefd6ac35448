"""Deprecated: moved to `avservo.reproduce.robustness`; this alias goes in the next release."""
from ._deprecated import alias

alias(__name__, "avservo.reproduce.robustness")
