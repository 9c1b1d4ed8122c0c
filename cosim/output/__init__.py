"""What a run leaves behind: the report table, the figures, the MCAP log and the run folder."""
