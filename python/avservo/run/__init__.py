"""The tools that run one config and write one output set, each a `Command`
of the command skeleton: `simulate` (`avservo simulate`) and `mujoco`
(`avservo mujoco`, which needs the extra avservo[mujoco] only when it runs). `avservo reproduce` is the
third command on the skeleton (`avservo.reproduce.pipeline`).

The package is named ``run``, not ``simulate``, which would shadow the public function
[`avservo.simulate()`][avservo.api.simulate].
"""
