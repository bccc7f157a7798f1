"""odin_cosim.cosim."""
