"""odin_cosim.control."""
