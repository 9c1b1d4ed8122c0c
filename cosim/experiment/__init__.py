"""The experiment: scenarios, the resolved set-up, plants, variants, designs, wiring and metrics."""
