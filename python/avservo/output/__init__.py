"""What every tool writes with: the document model (:mod:`~avservo.output.document`), number formatting
(:mod:`~avservo.output.numbers`), figure style and saving (:mod:`~avservo.output.figstyle`,
:mod:`~avservo.output.figfiles`), the parameter table (:mod:`~avservo.output.params`), output directories
(:mod:`~avservo.output.outdir`), progress bars (:mod:`~avservo.output.progress`) and the commands' errors
(:mod:`~avservo.output.errors`). It imports the library only, never a tool or the command line.
"""
