"""polysq: discrete element method for poly-superquadric particles (Wang & Ji, 2021)."""

__version__ = "0.1.0"
