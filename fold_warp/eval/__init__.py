"""Evaluation: the paper's metrics, zero-assistance rollouts, reports."""

from fold_warp.eval.metrics import aggregate, trajectory_metrics

__all__ = ["trajectory_metrics", "aggregate"]
