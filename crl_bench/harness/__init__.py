"""Downstream harness: evaluation of any ``reset()``/``act()`` agent, training, tables, plots."""
