"""Evaluation: benchmark suites, peers, metrics and reports."""
