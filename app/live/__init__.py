"""The live lab: one isolated simulation per browser tab, drawn with viser and relayed through our port."""
