"""The results directory: atomic writers and readers."""
