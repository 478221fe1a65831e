"""The digital twin in real time: fixed-step export (C, FMU), faults and health monitoring."""
