"""The ``grasp`` scenario (:mod:`.scenario`): its design constants and planned tuning
(:mod:`.design`), arm-object contacts (:mod:`.contact`), the event state machine
(:mod:`.events`) and its compiled per-step row (:mod:`.events_compiled`), the hold and
grip tests (:mod:`.hold`).
"""
