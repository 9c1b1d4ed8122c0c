"""The co-simulation engine: the fixed-step master, FMU and generic blocks, traces, SSP in and out.

It knows no scenario: the experiment layer (cosim.experiment) builds systems on it.
"""
