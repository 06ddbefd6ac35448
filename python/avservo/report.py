"""Deprecated: moved to `avservo.reproduce.report`, `avservo.output.figfiles`, `avservo.output.params`, `avservo.output.numbers`, `avservo.output.document`; this alias goes in the next release."""
from ._deprecated import alias

alias(__name__, "avservo.reproduce.report", "avservo.reproduce.params", "avservo.output.figfiles", "avservo.output.params", "avservo.output.numbers", "avservo.output.document", renamed={'_frac': 'frac'})
