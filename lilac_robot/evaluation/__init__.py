"""Evaluation: experiment runner, metrics, figures, reports."""
