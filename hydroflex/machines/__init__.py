"""Machine models: compositions of library components with their parameter sets."""
