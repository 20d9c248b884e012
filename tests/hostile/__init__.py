"""Hostile-user tests (issue 10): bad inputs, faults and signals."""
