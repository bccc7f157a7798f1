"""odin_cosim.fmu."""
