"""
What drives the nodes from outside: the demo driver, the latency and recording probes, and the
helpers that start DDS processes on this host.
"""
