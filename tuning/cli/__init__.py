"""Command lines: they parse, check and call; nothing imports them."""
