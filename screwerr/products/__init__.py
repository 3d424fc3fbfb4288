"""Result products: one module each (what a run reports besides the statistics)."""
