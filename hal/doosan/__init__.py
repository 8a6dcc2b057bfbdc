"""Doosan H2515 backends: a DRL server program on the controller and its Python client."""
