"""The reference stroke library: clips of the five skills and footwork, procedural or retargeted mocap."""
