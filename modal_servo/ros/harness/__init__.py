"""
What drives the nodes from outside.

The demo driver, the latency and recording probes, and the helpers that start DDS processes on
this host.
"""
