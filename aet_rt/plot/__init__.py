"""``aet-plot``: paper-style PNG figures from an ``aet-run`` recording (matplotlib is imported here only)."""
