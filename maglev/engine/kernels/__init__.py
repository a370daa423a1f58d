"""One compiled kernel per control architecture, in a module named after it (imported on first use)."""
