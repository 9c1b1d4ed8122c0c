"""Input shapers: the shaper value, designs (ZV ... EI, SI), residual vibration and the
settle-optimal design."""
