"""UVMS controller and fault-tolerant thrust allocation."""
