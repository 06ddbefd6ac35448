"""`avservo reproduce`: the pipeline (`pipeline`) and what it runs and writes:
the studies that settle the paper's ambiguities (`studies`), the sensing study
(`sensing`), the robustness maps (`robustness`), the
checks (`checks`), the figures (`figures`), the animation
(`animation`) and the report (`report`).
"""
