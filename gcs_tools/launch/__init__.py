"""Launching the vehicle: the fcu and sim processes, `up`, the warm-up, the Zenoh router."""
