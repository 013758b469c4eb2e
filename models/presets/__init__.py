"""Shipped model presets: the paper's bridge and train (Tables 1-3), simple and continuous beams,
and vehicle specifications (a model name with a preset or its parameters)."""
