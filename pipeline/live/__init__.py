"""``railvib watch``: follow a run while it is written, a causal lane, live hunting alarms."""
