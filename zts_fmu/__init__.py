"""zts_fmu: zero-time-delay input shaping, the product: shaper design, the ZTD algorithm, the fixed-step block, identification, the C core and its FMUs."""
