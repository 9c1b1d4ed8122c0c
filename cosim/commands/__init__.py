"""Sub-commands of the zts command line, one module each."""
