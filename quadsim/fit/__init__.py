"""Calibration against flight logs (work in progress)."""
