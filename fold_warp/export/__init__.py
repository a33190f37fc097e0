"""Exports: rollouts to USD."""
