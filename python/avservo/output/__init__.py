"""What every tool writes with: the document model (`document`), number formatting
(`numbers`), figure style and saving (`figstyle`,
`figfiles`), the parameter table (`params`), output directories
(`outdir`), progress bars (`progress`) and the commands' errors
(`errors`). It imports the library only, never a tool or the command line.
"""
