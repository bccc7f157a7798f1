"""odin_cosim.verify."""
