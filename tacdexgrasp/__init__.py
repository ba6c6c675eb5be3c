"""TacDexGrasp: compliant, robust dexterous grasping with tactile feedback."""

__version__ = "0.1.0"
