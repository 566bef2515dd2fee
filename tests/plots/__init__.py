"""Figure tests."""
