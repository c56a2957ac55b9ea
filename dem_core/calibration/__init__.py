"""Calibration of the modelling parameters (paper section 4): known, measured and derived."""
