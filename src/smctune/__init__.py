"""smctune."""
