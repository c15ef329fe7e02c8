"""Load-call-save glue of each subcommand (OpenSfM's "actions"): paths and
progress bars live here, numerics in the packages they call."""
