"""The model the robot runs: exported from the trained networks (export.py), quantised (quantize.py), and
loaded back with its metadata (deployed.py)."""
