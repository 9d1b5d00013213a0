"""One module per ``tune`` command."""
