"""jaxss."""
