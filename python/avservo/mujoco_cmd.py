"""Deprecated: moved to `avservo.cli.mujoco`; this alias goes in the next release."""
from ._deprecated import alias

alias(__name__, "avservo.cli.mujoco")
