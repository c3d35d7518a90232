"""Bundled data: the report's Table 2 calibration rows."""
