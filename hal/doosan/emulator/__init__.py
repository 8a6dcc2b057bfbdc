"""An emulated Doosan controller: the shipped DRL program on CPython, for tests and dry runs."""
