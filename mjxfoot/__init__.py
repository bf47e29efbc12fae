"""mjxfoot: MS-Human-700 lower body with contact-rich deformable feet on MuJoCo MJX."""

__version__ = "0.1.0"
