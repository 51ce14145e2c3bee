"""Co-simulation: the step protocol's scheduler and the tightly coupled reference."""
