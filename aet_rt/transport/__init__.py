"""Transport layer: the only code that awaits I/O."""
