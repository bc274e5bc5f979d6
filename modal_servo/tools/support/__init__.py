"""
What the commands share.

Progress and JSON output and the servo parameters every command takes (console), figures
(plots), and the Dask engine of `sweep --cluster` (cluster).
"""
