"""Built-in scenario files (TOML) of the co-simulation runner."""
