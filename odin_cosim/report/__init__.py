"""odin_cosim.report."""
