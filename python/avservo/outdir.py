"""Deprecated: moved to `avservo.output.outdir`; this alias goes in the next release."""
from ._deprecated import alias

alias(__name__, "avservo.output.outdir")
