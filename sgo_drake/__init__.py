"""sgo-drake: suspension-based gravity offloading rigs on Drake.

Implements Yan, Lu, Yang, Li, "Predefined-Time Robust Control for a Suspension-Based
Gravity Offloading System", Aerospace 12(6), 495 (2025), as Drake LeafSystems and Diagrams.
"""

__version__ = "0.1.0"
