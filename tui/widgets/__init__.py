"""The console's widgets, one small module each."""
