"""The tools that run one config and write one output set, each a :class:`~avservo.output.skeleton.Command`
of the command skeleton: :mod:`~avservo.run.simulate` (`avservo simulate`) and :mod:`~avservo.run.mujoco`
(`avservo mujoco`, which needs the extra avservo[mujoco] only when it runs). `avservo reproduce` is the
third command on the skeleton (:mod:`avservo.reproduce.pipeline`).

The package is named ``run``, not ``simulate``, which would shadow the public function
:func:`avservo.simulate`.
"""
