"""Command-line tools that are not the daemon (``aet-decode``)."""
