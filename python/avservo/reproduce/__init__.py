"""`avservo reproduce`: the pipeline (:mod:`~avservo.reproduce.pipeline`) and what it runs and writes:
the studies that settle the paper's ambiguities (:mod:`~avservo.reproduce.studies`), the sensing study
(:mod:`~avservo.reproduce.sensing`), the robustness maps (:mod:`~avservo.reproduce.robustness`), the
checks (:mod:`~avservo.reproduce.checks`), the figures (:mod:`~avservo.reproduce.figures`), the animation
(:mod:`~avservo.reproduce.animation`) and the report (:mod:`~avservo.reproduce.report`).
"""
