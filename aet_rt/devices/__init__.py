"""Async device drivers: one per bus or link, built on ``protocols/`` and ``aet_rt.transport``."""
