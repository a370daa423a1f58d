"""Controller design from specification, one module per source, and the paper check."""
