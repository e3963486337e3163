"""
Studies: many offline runs of the strategies over suites of records, amplitudes, damper models
and model errors, and their evaluation in the form of the structural-control benchmark
problems (criteria normalised by the uncontrolled structure on the same record and amplitude),
summarised over the records as tables and figures.
"""
