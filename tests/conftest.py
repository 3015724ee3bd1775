"""Test configuration shared by the unit tests."""
