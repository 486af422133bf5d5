"""The cell manager: robot cells added on request and started in their own namespace."""
