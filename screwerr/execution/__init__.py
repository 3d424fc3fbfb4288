"""Where blocks run: in-process threads (local), one block's computation (blocks)."""
