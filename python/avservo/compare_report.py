"""Deprecated: moved to `avservo.compare.report`; this alias goes in the next release."""
from ._deprecated import alias

alias(__name__, "avservo.compare.report")
