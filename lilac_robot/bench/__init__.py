"""Benchmarks behind `lilac bench NAME`: each module NAME.py has run(args) -> dict (printed as JSON)."""
