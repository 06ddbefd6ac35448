"""Deprecated: moved to `avservo.reproduce.figures`, `avservo.output.figstyle`; this alias goes in the next release."""
from ._deprecated import alias

alias(__name__, "avservo.reproduce.figures", "avservo.output.figstyle", renamed={'_fig': 'new_figure', '_finish': 'finish', '_plain_log_y': 'plain_log_y', '_rms_series': 'rms_series', '_legend_below': 'legend_below'})
