"""The command lines of mjswarm: parsing, one-line errors; nothing below imports them."""
