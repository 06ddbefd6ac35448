"""Deprecated: moved to `avservo.cli.animate`, `avservo.reproduce.animation`; this alias goes in the next release."""
from ._deprecated import alias

alias(__name__, "avservo.cli.animate", "avservo.reproduce.animation")
