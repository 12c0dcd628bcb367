"""Simulated users: a noise-free oracle and a population with human-like imperfections."""
