"""odin_cosim.scenarios."""
