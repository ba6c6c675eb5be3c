"""What runs around an episode: the rig factory, the checks of a run's names, the prediction
stage, the transport scenarios, the per-tick record and the episode's metrics."""
