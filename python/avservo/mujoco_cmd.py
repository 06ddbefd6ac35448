"""Deprecated: moved to `avservo.cli.mujoco` (the command line) and `avservo.run.mujoco` (the work); this alias goes in the next release."""
from ._deprecated import alias

alias(__name__, "avservo.cli.mujoco", "avservo.run.mujoco")
