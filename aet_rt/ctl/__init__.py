"""``aet-ctl``: the operator's client for a running ``aet-run --operator`` (docs/operator.md#aet-ctl)."""
