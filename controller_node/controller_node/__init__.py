"""controller_node: the bench's AMB controller on the hardware-in-the-loop topics (see node.py)."""
