"""Scoring a policy: open loop on logged datasets, closed loop in the scenario suite."""
