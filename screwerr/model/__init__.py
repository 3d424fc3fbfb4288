"""What the virtual screws are: mechanisms and error sources."""
