"""Planners: the protocol (``base``), the TAPF baseline (``tapf``) and SCD-SAPF (``scd_sapf``)."""
