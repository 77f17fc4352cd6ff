"""Introspection: skill identification, anomaly detection and diagnosis on live samples."""
