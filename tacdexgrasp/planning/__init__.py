"""Grasp planning: the prediction stage of Algorithm 1 (pregrasp and grasp from a cloud)."""
