"""Pictures of the outputs (matplotlib): the demo's figures, one module per product."""
