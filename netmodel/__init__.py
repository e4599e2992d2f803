"""netmodel: pore-network drying of deformable granular media (Borgman & Holtzman 2020)."""

__version__ = "0.1.0"
