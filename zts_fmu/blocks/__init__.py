"""The zero-time-delay shaper at a fixed step: the rule, the block forms, scheduling, t_acc, the C
core."""
