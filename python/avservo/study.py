"""Deprecated: moved to `avservo.sweep`; this alias goes in the next release."""
from ._deprecated import alias

alias(__name__, "avservo.sweep", renamed={'_parse_path': 'parse_path', '_Overrides': 'Overrides', '_set_path': 'set_path', '_PATH': 'PATH', '_flatten_set': 'flatten_set', '_field_value': 'field_value', '_coerce': 'coerce', '_Run': 'Run'})
