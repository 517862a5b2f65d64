"""rhddp."""
