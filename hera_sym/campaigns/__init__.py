"""hera_sym.campaigns: Monte Carlo campaigns: campaign files, sampling, runner,
executors, records, statistics."""
