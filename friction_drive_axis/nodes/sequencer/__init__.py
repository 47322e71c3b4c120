"""The ``step_sequencer`` node: step plans and single steps through services, measured live."""
