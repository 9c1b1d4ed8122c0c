"""Fixed-step co-simulation master, scenarios, metrics, plots, MCAP logs, sweeps, the CLI."""
