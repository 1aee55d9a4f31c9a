"""``aet-hil``: the simulated vehicle served on real device paths (ptys, UDP) for a runtime on the same machine,
with fault injection over a control port."""
